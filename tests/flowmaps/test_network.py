import dataclasses

import pytest
import torch

from flowmaps.configs import TIME_ENCODINGS
from flowmaps.embeddings import BoxEmbedding, ClockEmbedding, HorizonEmbedding, SceneClassEmbedding
from flowmaps.network import FlowMapsNetwork
from flowmaps.tokens import OBJECT, RECEPTACLE, SceneTokens

LATENT = 4


def velocity_inputs(batch: int, samples: int = 1, seed: int = 0):
    generator = torch.Generator().manual_seed(seed)
    return (
        torch.randn(batch, samples, LATENT, generator=generator),
        torch.rand(batch, generator=generator),
        torch.randint(0, 672, (batch,), generator=generator),
        torch.randint(0, 41, (batch,), generator=generator),
    )


def replace(scene: SceneTokens, **changes) -> SceneTokens:
    return dataclasses.replace(scene, **changes)


def test_untrained_network_outputs_zero_velocity(config, scenes):
    network = FlowMapsNetwork(config.network, config.latent_dim)
    z, t, tau_f, query = velocity_inputs(scenes.batch_size, samples=3)
    assert torch.equal(network(z, t, tau_f, query, scenes), torch.zeros_like(z))


def test_untrained_network_still_learns_through_the_head(config, scenes):
    network = FlowMapsNetwork(config.network, config.latent_dim)
    network(*velocity_inputs(scenes.batch_size), scenes).sum().backward()
    assert float(network.final_layer.linear.weight.grad.abs().sum()) > 0


@pytest.mark.parametrize("time_encoding", TIME_ENCODINGS)
def test_map_encoder_is_permutation_equivariant_and_the_velocity_invariant(
    scenes, time_encoding, tiny_config, network_with_random_gates
):
    network = network_with_random_gates(tiny_config(time_encoding=time_encoding))
    permutation = torch.randperm(scenes.boxes.shape[1], generator=torch.Generator().manual_seed(1))
    shuffled = replace(
        scenes,
        boxes=scenes.boxes[:, permutation],
        class_ids=scenes.class_ids[:, permutation],
        type_flags=scenes.type_flags[:, permutation],
        padding_mask=scenes.padding_mask[:, permutation],
    )
    with torch.no_grad():
        context, shuffled_context = network.encode_scene(scenes), network.encode_scene(shuffled)
        real = ~scenes.padding_mask
        torch.testing.assert_close(
            shuffled_context.tokens[:, torch.argsort(permutation)][real], context.tokens[real], atol=1e-5, rtol=1e-5
        )
        inputs = velocity_inputs(scenes.batch_size, samples=2)
        velocity = network(*inputs, scenes)
        torch.testing.assert_close(network(*inputs, shuffled), velocity, atol=1e-5, rtol=1e-5)
    assert float(velocity.abs().mean()) > 1e-2


def test_padding_tokens_do_not_change_the_velocity(config, scenes, network_with_random_gates):
    network = network_with_random_gates(config)
    padded = scenes.padding_mask
    noisy = replace(scenes, boxes=torch.where(padded[..., None], torch.rand_like(scenes.boxes), scenes.boxes))
    with torch.no_grad():
        inputs = velocity_inputs(scenes.batch_size)
        torch.testing.assert_close(network(*inputs, noisy), network(*inputs, scenes), atol=1e-5, rtol=1e-5)


def test_shared_keys_values_path_equals_per_sample_path(config, scenes, network_with_random_gates):
    """Q queries of one scene with M samples each, against Q * M independent rows."""
    network = network_with_random_gates(config)
    queries, samples = 3, 5
    z, t, tau_f, query = velocity_inputs(queries, samples)
    key_inputs = []
    hook = network.blocks[0].attention.key.register_forward_hook(lambda m, args, out: key_inputs.append(args[0].shape))
    with torch.no_grad():
        context = network.encode_scene(scenes.index(torch.tensor([1])))
        shared = network.velocity(z, t, tau_f, query, context.index(torch.zeros(queries, dtype=torch.long)), fold=False)
        per_sample = network.velocity(
            z.reshape(queries * samples, 1, LATENT),
            t.repeat_interleave(samples),
            tau_f.repeat_interleave(samples),
            query.repeat_interleave(samples),
            context.index(torch.zeros(queries * samples, dtype=torch.long)),
            fold=False,
        )
    hook.remove()
    torch.testing.assert_close(shared, per_sample.reshape(queries, samples, LATENT), atol=1e-5, rtol=1e-5)
    # The shared path projected keys once per query, the per-sample path once per sample.
    assert [shape[0] for shape in key_inputs] == [queries, queries * samples]
    assert float(shared.abs().mean()) > 1e-2


@pytest.mark.parametrize("samples", [1, 3])
def test_folded_attention_equals_projected_keys_and_values(config, scenes, samples, network_with_random_gates):
    """Training's folded cross-attention (W_k on the queries, W_v after the average) is the same function
    as projecting the modulated context, in value and in every parameter's gradient, padding included;
    so is attending to each scene once for its consecutive rows (rows_per_scene)."""
    network = network_with_random_gates(config)  # eval: the map encoder's dropout would differ per pass
    rows = torch.tensor([0, 0, 1, 1, 2, 2, 3, 3])
    inputs = velocity_inputs(len(rows), samples, seed=5)
    results = []
    for fold, grouped in ((False, False), (True, False), (True, True), (False, True)):
        network.zero_grad()
        context = network.encode_scene(scenes)
        velocity = (
            network.velocity(*inputs, context, fold=fold, rows_per_scene=2)
            if grouped
            else network.velocity(*inputs, context.index(rows), fold=fold)
        )
        (velocity * torch.linspace(-1, 1, velocity.numel()).view_as(velocity)).sum().backward()
        results.append((velocity.detach(), {name: p.grad.clone() for name, p in network.named_parameters()}))
    projected, projected_grads = results[0]
    assert float(projected.abs().mean()) > 1e-2
    assert float(projected_grads["blocks.0.attention.key.weight"].abs().sum()) > 0
    for velocity, grads in results[1:]:
        torch.testing.assert_close(velocity, projected, atol=1e-5, rtol=1e-5)
        for name, grad in projected_grads.items():
            torch.testing.assert_close(grads[name], grad, atol=1e-5, rtol=1e-4, msg=name)


def test_velocity_folds_only_where_it_is_cheaper():
    from flowmaps.network import folding_pays

    assert folding_pays(1, 32, 128, 4) and folding_pays(1, 32, 256, 8)
    assert not folding_pays(25, 32, 128, 4) and not folding_pays(25, 32, 256, 8)


@pytest.mark.parametrize("rows", [1, 3])
def test_modulated_norm_is_layer_norm_then_adaln(rows):
    """The fused one-row path and the general path both equal LN(x) (1 + g) + b."""
    from flowmaps.network import modulated_norm, normalise

    generator = torch.Generator().manual_seed(4)
    x, shift, gain = (torch.randn(shape, generator=generator) for shape in ((rows, 5, 8), (rows, 1, 8), (rows, 1, 8)))
    torch.testing.assert_close(
        modulated_norm(x, shift, 1 + gain), normalise(x) * (1 + gain) + shift, atol=1e-6, rtol=1e-6
    )


def test_velocity_rejects_a_missing_sample_axis_with_a_hint(config, scenes):
    network = FlowMapsNetwork(config.network, config.latent_dim)
    z, t, tau_f, query = velocity_inputs(scenes.batch_size)
    with pytest.raises(ValueError, match=r"z_t must have shape \[B, M, d_z\].*z_t\[:, None\]"):
        network(z[:, 0], t, tau_f, query, scenes)
    with pytest.raises(ValueError, match=r"tau_f must have shape \[B\] = \[4\]"):
        network(z, t, tau_f[:2], query, scenes)


def test_query_class_conditions_the_velocity_unless_ablated(scenes, tiny_config, network_with_random_gates):
    for ablated in (False, True):
        network = network_with_random_gates(tiny_config(no_query_class=ablated))
        z, t, tau_f, query = velocity_inputs(scenes.batch_size)
        with torch.no_grad():
            change = (network(z, t, tau_f, query, scenes) - network(z, t, tau_f, (query + 1) % 41, scenes)).abs().max()
        assert (float(change) == 0.0) == ablated


def test_scene_classes_matter_unless_ablated(scenes, tiny_config, network_with_random_gates):
    other_classes = torch.where(
        scenes.type_flags == RECEPTACLE, (scenes.class_ids + 1) % 17, (scenes.class_ids + 1) % 41
    )
    for ablated in (False, True):
        network = network_with_random_gates(tiny_config(no_scene_class=ablated))
        inputs = velocity_inputs(scenes.batch_size)
        with torch.no_grad():
            change = (network(*inputs, scenes) - network(*inputs, replace(scenes, class_ids=other_classes))).abs().max()
        assert (float(change) == 0.0) == ablated


def test_type_flags_are_ignored_only_without_type_and_class_embeddings(scenes, tiny_config, network_with_random_gates):
    flipped = replace(scenes, type_flags=torch.where(scenes.class_ids < 17, 1 - scenes.type_flags, OBJECT))
    for ablated in (False, True):
        network = network_with_random_gates(tiny_config(no_type_emb=ablated, no_scene_class=True))
        inputs = velocity_inputs(scenes.batch_size)
        with torch.no_grad():
            change = (network(*inputs, scenes) - network(*inputs, flipped)).abs().max()
        assert (float(change) == 0.0) == ablated


def test_without_scene_encoder_tokens_do_not_see_each_other(scenes, tiny_config, network_with_random_gates):
    moved = scenes.boxes.clone()
    moved[:, 0] = torch.rand(scenes.batch_size, 6)
    for ablated in (False, True):
        network = network_with_random_gates(tiny_config(no_scene_encoder=ablated))
        with torch.no_grad():
            before = network.encode_scene(scenes).tokens[:, 1]
            after = network.encode_scene(replace(scenes, boxes=moved)).tokens[:, 1]
        assert (float((before - after).abs().max()) == 0.0) == ablated


def test_linear_bbox_embedding_is_affine_and_the_default_is_not():
    torch.manual_seed(0)
    a, b = torch.rand(10, 6), torch.rand(10, 6)
    for linear in (False, True):
        embedding = BoxEmbedding(16, linear=linear)
        with torch.no_grad():
            gap = (embedding(0.3 * a + 0.7 * b) - (0.3 * embedding(a) + 0.7 * embedding(b))).abs().max()
        assert (float(gap) < 1e-5) == linear


def test_scene_class_embedding_uses_separate_tables_by_type():
    torch.manual_seed(0)
    embedding = SceneClassEmbedding(8)
    ids = torch.tensor([[3, 3, 40]])
    out = embedding(ids, torch.tensor([[RECEPTACLE, OBJECT, OBJECT]]))
    torch.testing.assert_close(out[0, 0], embedding.receptacle.mlp(embedding.receptacle.table.weight[3]))
    torch.testing.assert_close(out[0, 1], embedding.object.mlp(embedding.object.table.weight[3]))
    torch.testing.assert_close(out[0, 2], embedding.object.mlp(embedding.object.table.weight[40]))


def test_only_the_clock_encoding_conditions_on_the_horizon(tiny_config, network_with_random_gates):
    """With the clock encoding c depends on tau_f - tau; with the paper's tables tau reaches the
    network only through the scene tokens, never through c."""
    t, tau_f, query = torch.full((3,), 0.3), torch.full((3,), 300), torch.full((3,), 5)
    tau = torch.tensor([299, 200, 10])
    for time_encoding, depends in (("tables", False), ("clock", True)):
        network = network_with_random_gates(tiny_config(time_encoding=time_encoding))
        c = network.conditioning(t, tau_f, query, tau)
        assert torch.allclose(c[0], c[1]) != depends and torch.allclose(c[0], c[2]) != depends
        assert (network.horizon_embedding is not None) == depends


def test_clock_embedding_repeats_every_week_and_tells_the_hours_apart():
    embedding = ClockEmbedding(16)
    hours = torch.arange(0, 168)
    week, next_week = embedding(hours), embedding(hours + 168)
    torch.testing.assert_close(week, next_week, atol=1e-4, rtol=1e-4)
    assert float(torch.cdist(week, week).add(torch.eye(168) * 1e3).min()) > 1e-4  # no two hours of a week alike


def test_horizon_embedding_counts_a_negative_horizon_as_zero_and_varies_with_it():
    embedding = HorizonEmbedding(16)
    out = embedding(torch.tensor([-5, 0, 1, 24, 671]))
    torch.testing.assert_close(out[0], out[1])
    assert all(not torch.allclose(out[i], out[i + 1]) for i in range(1, 4))
