"""Inference: the sampling plan equals the step-by-step velocity, and the frozen graphs equal the eager ones."""

import pytest
import torch

from flowmaps import inference
from flowmaps.configs import TIME_ENCODINGS
from tests.flowmaps.test_network import velocity_inputs


@pytest.mark.parametrize("time_encoding", TIME_ENCODINGS)
@pytest.mark.parametrize("rows", [[0], [0, 0, 0], [0, 1, 0]], ids=["one query", "one scene", "two scenes"])
def test_planned_velocity_equals_the_step_by_step_velocity(
    scenes, rows, time_encoding, tiny_config, network_with_random_gates
):
    """The plan batches every solver time's conditioning and keys/values; each step must match `velocity`.

    One query runs the fused LayerNorm modulation; rows of one scene drop the padded tokens' keys and
    attend without a mask; rows of two scenes (different padding) keep the mask."""
    from flowmaps.flow import evaluation_times, ode_solve

    network = network_with_random_gates(tiny_config(time_encoding=time_encoding))
    queries, samples = len(rows), 4
    z, _, tau_f, query = velocity_inputs(queries, samples, seed=3)
    assert scenes.padding_mask[0].any() and not torch.equal(scenes.padding_mask[0], scenes.padding_mask[1])
    with torch.no_grad():
        context = network.encode_scene(scenes).index(torch.tensor(rows))
        times = evaluation_times("euler", 20)
        plan = inference.plan(network, times, tau_f, query, context)
        assert (plan.keep is None) == (len(set(rows)) == 1)
        for t in times[[0, 7, 19]]:
            torch.testing.assert_close(
                plan(z, t), network.velocity(z, t.expand(queries), tau_f, query, context), atol=1e-5, rtol=1e-5
            )
        planned = ode_solve(plan, z)
        stepwise = ode_solve(lambda x, t: network.velocity(x, t.expand(queries), tau_f, query, context), z)
    torch.testing.assert_close(planned, stepwise, atol=1e-5, rtol=1e-5)
    assert float((planned - z).abs().mean()) > 1e-2
    with pytest.raises(ValueError, match="not one of the planned times"):
        plan(z, torch.tensor(0.5125))


@pytest.mark.parametrize("time_encoding", TIME_ENCODINGS)
def test_frozen_plan_runs_the_same_arithmetic(scenes, time_encoding, tiny_config, network_with_random_gates):
    """The TorchScript-frozen step and map encoder equal the eager ones exactly, for one row and for
    several rows of one scene, at other sample, token and scene counts than the traced ones, and
    follow weights that load_state_dict replaced."""
    from flowmaps.flow import evaluation_times

    network = network_with_random_gates(tiny_config(time_encoding=time_encoding))
    times = evaluation_times("euler", 20)
    with torch.inference_mode():
        encoded = network.encode_scene(scenes)
        for scene, queries, samples in ((0, 1, 4), (2, 1, 9), (0, 3, 4), (3, 3, 2)):
            context = encoded.index(torch.full((queries,), scene))
            z, _, tau_f, query = velocity_inputs(queries, samples, seed=scene)
            frozen = inference.plan(network, times, tau_f, query, context, frozen=True)
            eager = inference.plan(network, times, tau_f, query, context)
            assert frozen.step is not None and eager.step is None
            for t in times[[0, 11, 19]]:
                assert torch.equal(frozen(z, t), eager(z, t))
        assert sorted(network._frozen_graphs) == ["velocity_one_row_False", "velocity_one_row_True"]  # then reused
        assert float(frozen(z, times[5]).abs().mean()) > 1e-2
        assert torch.equal(inference.encode_scene(network, scenes, frozen=True).tokens, encoded.tokens)
        one = scenes.index(torch.tensor([2]))
        assert torch.equal(inference.encode_scene(network, one, frozen=True).tokens, network.encode_scene(one).tokens)
    # New tensors (in-place changes reach the frozen graphs, which share the weights' storage).
    state = {name: value + 0.5 * (name == "final_layer.linear.bias") for name, value in network.state_dict().items()}
    network.load_state_dict(state, assign=True)
    with torch.inference_mode():
        assert torch.equal(inference.encode_scene(network, one, frozen=True).tokens, network.encode_scene(one).tokens)
        assert torch.equal(
            inference.plan(network, times, tau_f, query, context, frozen=True)(z, times[5]),
            inference.plan(network, times, tau_f, query, context)(z, times[5]),
        )
        two_scenes = encoded.index(torch.tensor([0, 1, 0]))
        assert inference.plan(network, times, tau_f, query, two_scenes, frozen=True).step is None  # masked: eager
        assert inference.plan(network.train(), times, tau_f, query, context, frozen=True).step is None
    import copy

    assert copy.deepcopy(network)._frozen_graphs == {} and network._frozen_graphs  # copies trace their own
