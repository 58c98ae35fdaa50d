import dataclasses
import json
import math

import pytest
import torch

import flowmaps.data
import flowmaps.train
import flowmaps.train_vae
from flowmaps.checkpoints import load_checkpoint, read_checkpoint_config
from flowmaps.configs import OptimiserConfig
from flowmaps.data import TrainingBatch
from flowmaps.flow import condot_path, ode_solve, ot_coupling, sample_logit_normal
from flowmaps.network import FlowMapsNetwork
from flowmaps.tokens import SceneTokens
from flowmaps.train import flow_matching_loss, learning_rate, train_flow, train_vae
from flowmaps.vae import VAE, compute_latent_statistics


def test_learning_rate_warms_up_linearly_then_decays_by_cosine_to_zero():
    config = OptimiserConfig(iterations=110, lr=1.0, warmup_steps=10)
    assert [learning_rate(step, config) for step in (0, 4, 9)] == pytest.approx([0.1, 0.5, 1.0])
    assert learning_rate(10, config) == pytest.approx(1.0)
    assert learning_rate(60, config) == pytest.approx(0.5)
    assert learning_rate(110, config) == pytest.approx(0.0, abs=1e-12)


def test_cdit_learns_a_two_mode_target_per_query_class(rng, tiny_config, random_scene):
    """Class 0 lives at (+-1.5, 0), class 1 at (0, +-1.5): samples must cover both modes of their class."""
    torch.manual_seed(0)
    config = tiny_config()
    network = FlowMapsNetwork(config.network, latent_dim=2)
    optimizer = torch.optim.AdamW(network.parameters(), lr=2e-3)
    generator = torch.Generator().manual_seed(0)
    modes = torch.tensor([[[1.5, 0.0], [-1.5, 0.0]], [[0.0, 1.5], [0.0, -1.5]]])
    batch = 128
    scene = random_scene(rng).index(torch.zeros(batch, dtype=torch.long))
    tau_f = torch.full((batch,), 100)
    for _ in range(300):
        query = torch.randint(0, 2, (batch,), generator=generator)
        z1 = modes[query, torch.randint(0, 2, (batch,), generator=generator)] + 0.1 * torch.randn(
            batch, 2, generator=generator
        )
        z0 = torch.randn(batch, 2, generator=generator)
        path = condot_path(z0[ot_coupling(z0, z1)], z1, sample_logit_normal(batch, generator))
        loss = (network(path.z_t[:, None], path.t, tau_f, query, scene)[:, 0] - path.target_velocity).square().mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    network.eval()
    with torch.no_grad():
        context = network.encode_scene(scene.index(torch.zeros(2, dtype=torch.long)))
        z0 = torch.randn(2, 400, 2, generator=generator)
        queries = torch.tensor([0, 1])
        samples = ode_solve(lambda z, t: network.velocity(z, t.expand(2), tau_f[:2], queries, context), z0)
    for query in (0, 1):
        distances = torch.cdist(samples[query], modes[query])
        near = distances.min(dim=1).values < 0.5
        assert float(near.float().mean()) > 0.8
        share = torch.bincount(distances.argmin(dim=1)[near], minlength=2) / near.sum()
        assert float(share.min()) > 0.3, share


def test_train_vae_and_flow_write_logs_and_checkpoints_and_resume(tmp_path, tiny_config, synthetic_batches):
    torch.manual_seed(0)
    config = tiny_config()
    vae = VAE(config.vae, config.latent_dim)
    validation = lambda: synthetic_batches(seed=99, limit=2)
    statistics = train_vae(
        vae,
        config,
        synthetic_batches(seed=1),
        tmp_path / "vae",
        torch.Generator().manual_seed(0),
        validation_batches=validation,
        progress=False,
    )
    assert statistics.mean.shape == (4,) and bool((statistics.std > 0).all())
    vae_log = [json.loads(line) for line in (tmp_path / "vae" / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in vae_log if "loss" in r] == [5, 10, 15, 20]
    assert [r["step"] for r in vae_log if "validation_loss" in r] == [10, 20]
    assert all(math.isfinite(r["loss"]) and r["samples_per_s"] > 0 for r in vae_log if "loss" in r)
    saved = load_checkpoint(tmp_path / "vae" / "last", {"vae": VAE(config.vae, config.latent_dim)})
    assert saved.step == 20
    torch.testing.assert_close(saved.latent_statistics.mean, statistics.mean)
    again = train_vae(
        VAE(config.vae, config.latent_dim),
        config,
        iter(()),
        tmp_path / "vae",
        torch.Generator().manual_seed(0),
        validation_batches=validation,
        progress=False,
    )
    torch.testing.assert_close(again.mean, statistics.mean)  # a finished VAE returns at once, no batch drawn

    class Interrupted(Exception):
        pass

    def interrupted_after(batches, count):
        for index, batch in enumerate(batches):
            if index == count:
                raise Interrupted
            yield batch

    network = FlowMapsNetwork(config.network, config.latent_dim)
    with pytest.raises(Interrupted):
        train_flow(
            network,
            vae,
            statistics,
            config,
            interrupted_after(synthetic_batches(seed=2), 13),
            tmp_path / "flow",
            torch.Generator().manual_seed(0),
            validation_batches=validation,
            progress=False,
            snapshot_every=5,
        )
    assert load_checkpoint(tmp_path / "flow" / "last", {}).step == 10
    resumed = FlowMapsNetwork(config.network, config.latent_dim)
    ema = train_flow(
        resumed,
        vae,
        statistics,
        config,
        synthetic_batches(seed=3),
        tmp_path / "flow",
        torch.Generator().manual_seed(0),
        validation_batches=validation,
        progress=False,
        snapshot_every=5,
    )
    # Snapshots at every multiple of 5, those of the interrupted run kept; each loads like last/.
    snapshots = sorted(p.name for p in (tmp_path / "flow" / "snapshots").iterdir())
    assert snapshots == ["step000005", "step000010", "step000015", "step000020"]
    snapshot = load_checkpoint(tmp_path / "flow" / "snapshots" / "step000015", {})
    assert snapshot.step == 15 and snapshot.latent_statistics is not None
    log = [json.loads(line) for line in (tmp_path / "flow" / "metrics.jsonl").read_text().splitlines()]
    # Steps 5, 10 from the first run; the resumed run starts after the checkpoint at 10 (no repeat of 15).
    assert [r["step"] for r in log if "loss" in r] == [5, 10, 15, 20]
    assert [r["step"] for r in log if "validation_loss" in r] == [10, 20]
    final = load_checkpoint(tmp_path / "flow" / "last", {"ema": FlowMapsNetwork(config.network, config.latent_dim)})
    assert final.step == 20 and final.latent_statistics is not None
    assert read_checkpoint_config(tmp_path / "flow" / "last") == config
    assert not torch.equal(ema.final_layer.linear.weight, torch.zeros_like(ema.final_layer.linear.weight))
    assert not torch.equal(ema.final_layer.linear.weight, resumed.final_layer.linear.weight)


def test_resuming_with_a_different_config_names_the_field(tmp_path, tiny_config, synthetic_batches):
    torch.manual_seed(0)
    config = tiny_config()
    vae = VAE(config.vae, config.latent_dim)
    train_vae(
        vae,
        config,
        synthetic_batches(seed=1),
        tmp_path,
        torch.Generator().manual_seed(0),
        statistics_batches=lambda: synthetic_batches(seed=5, limit=1),
        progress=False,
    )
    changed = dataclasses.replace(config, vae_training=dataclasses.replace(config.vae_training, lr=5e-4))
    with pytest.raises(ValueError, match=r"vae_training.lr: checkpoint 0.001, expected 0.0005"):
        train_vae(
            VAE(config.vae, config.latent_dim),
            changed,
            synthetic_batches(seed=1),
            tmp_path,
            torch.Generator().manual_seed(0),
            statistics_batches=lambda: synthetic_batches(seed=5, limit=1),
            progress=False,
        )


@pytest.mark.parametrize("option", [None, "query_box", "query_token"], ids=["class", "query_box", "query_token"])
@pytest.mark.parametrize("order", [[0, 0, 1, 1, 2, 2], [2, 0, 1, 1, 0, 2]], ids=["runs", "shuffled"])
def test_shared_scenes_give_the_loss_of_repeated_scenes(rng, order, option, tiny_config, random_scene):
    """scene_index encodes each scene once; the loss (and its gradient) equals that of a batch
    that repeats the scene per sample. Runs of equal length (what collate makes) attend to the
    scenes without copying them per row; any other index copies them. With query_token, each sample's
    queried object token is picked from its shared scene."""
    config = tiny_config(**({option: True} if option else {}))
    network = FlowMapsNetwork(config.network, config.latent_dim).eval()  # no dropout draws
    for block in network.blocks:  # live gates, so the context reaches the loss
        torch.nn.init.normal_(block.modulation[-1].weight, std=0.1)
    torch.nn.init.normal_(network.final_layer.linear.weight, std=0.1)
    vae = VAE(config.vae, config.latent_dim).eval()
    statistics = compute_latent_statistics(
        vae, [(torch.rand(8, 6), torch.zeros(8, dtype=torch.long))], torch.Generator().manual_seed(0)
    )
    scenes = SceneTokens.cat([random_scene(rng) for _ in range(3)])
    index = torch.tensor(order)
    common = dict(
        query_class=torch.tensor([1, 2, 3, 4, 5, 6]),
        tau_f=torch.tensor([600, 610, 620, 630, 640, 650]),
        target_boxes=torch.rand(6, 6),
        query_boxes=torch.rand(6, 6),
        query_tokens=torch.tensor([6, 9, 7, 6, 8, 9]),  # objects of scenes of 6 receptacles and 4 objects
    )
    shared = TrainingBatch(scene=scenes, scene_index=index, **common)
    repeated = TrainingBatch(scene=scenes.index(index), **common)
    losses, gradients = [], []
    for batch in (shared, repeated):
        network.zero_grad()
        loss = flow_matching_loss(network, vae, statistics, batch, torch.Generator().manual_seed(3))
        loss.backward()
        losses.append(float(loss.detach()))
        gradients.append({name: p.grad.clone() for name, p in network.named_parameters() if p.grad is not None})
    assert losses[0] == pytest.approx(losses[1], rel=1e-5)
    assert float(gradients[1]["map_encoder.box_embedding.output_norm.weight"].abs().max()) > 0
    if option == "query_token":  # the loss reaches the encoder's tokens through c too
        assert float(gradients[1]["query_token_projection.0.weight"].abs().max()) > 0
    assert gradients[0].keys() == gradients[1].keys()
    assert all(torch.allclose(gradients[0][name], gradients[1][name], atol=1e-6) for name in gradients[0])
    assert shared.size == 6 and scenes.batch_size == 3
    with pytest.raises(ValueError, match=r"3 scenes for 6 samples; give scene_index"):
        TrainingBatch(scene=scenes, **common)
    with pytest.raises(ValueError, match=r"scene_index must index the 3 scenes"):
        TrainingBatch(scene=scenes, scene_index=index + 1, **common)


def test_coupling_switch_pairs_the_noise_by_ot_or_leaves_it_unpaired(monkeypatch, rng, tiny_config, random_scene):
    """ "ot" permutes z0 by the batch's OT plan; "independent" keeps the draw: with the same generator,
    the independent loss equals the OT loss computed under an identity plan."""
    import flowmaps.train as train_module

    config = tiny_config()
    network = FlowMapsNetwork(config.network, config.latent_dim).eval()
    torch.nn.init.normal_(network.final_layer.linear.weight, std=0.1)
    vae = VAE(config.vae, config.latent_dim).eval()
    statistics = compute_latent_statistics(
        vae, [(torch.rand(8, 6), torch.zeros(8, dtype=torch.long))], torch.Generator().manual_seed(0)
    )
    scene = SceneTokens.cat([random_scene(rng) for _ in range(6)])
    batch = TrainingBatch(
        scene=scene,
        query_class=torch.tensor([1, 2, 3, 4, 5, 6]),
        tau_f=torch.tensor([600, 610, 620, 630, 640, 650]),
        target_boxes=torch.rand(6, 6),
    )

    def loss(coupling):
        return float(flow_matching_loss(network, vae, statistics, batch, torch.Generator().manual_seed(3), coupling))

    ot, independent = loss("ot"), loss("independent")
    assert ot != pytest.approx(independent, rel=1e-6)  # six random draws: the OT plan is not the identity
    monkeypatch.setattr(train_module, "ot_coupling", lambda z0, z1: torch.arange(z0.shape[0]))
    assert loss("ot") == pytest.approx(independent, rel=1e-6)
    with pytest.raises(ValueError, match=r"coupling must be one of \['ot', 'independent'\]; got 'sinkhorn'"):
        loss("sinkhorn")


def test_a_configuration_with_the_same_vae_settings_reuses_the_trained_vae(
    data_root, tmp_path, monkeypatch, capsys, tiny_config
):
    """A longer flow schedule with another time encoding and an ablation after `cpu`: the flow trains on
    the VAE already there, without retraining it."""
    longer = lambda: dataclasses.replace(
        tiny_config(time_encoding="clock").with_ablations("no_query_class"),
        name="tiny_long",
        flow_training=dataclasses.replace(tiny_config().flow_training, iterations=30),
    )
    other_vae = lambda: dataclasses.replace(
        tiny_config(), name="tiny_wide", vae=dataclasses.replace(tiny_config().vae, width=48)
    )
    for name, factory in (("tiny", tiny_config), ("tiny_long", longer), ("tiny_wide", other_vae)):
        monkeypatch.setitem(flowmaps.data.CONFIGS, name, factory)
    common = ["--habit", "1", "--data", str(data_root), "--out", str(tmp_path), "--threads", "1"]
    assert flowmaps.train_vae.main(common + ["--config", "tiny"]) == 0
    assert flowmaps.train.main(common + ["--config", "tiny_wide"]) == 2  # its VAE differs: train it first
    assert "python -m flowmaps.train_vae --habit 1 --config tiny_wide" in capsys.readouterr().err
    assert flowmaps.train.main(common + ["--config", "tiny_long"]) == 0
    assert "reusing the VAE of" in capsys.readouterr().out
    adopted = read_checkpoint_config(tmp_path / "habit1" / "tiny_long" / "vae" / "last")
    assert adopted == tiny_config()  # the copy says where it came from
    flow = json.loads((tmp_path / "habit1" / "tiny_long" / "flow" / "last" / "checkpoint.json").read_text())
    assert flow["step"] == 30 and flow["config"]["name"] == "tiny_long"
    vae_a = (tmp_path / "habit1" / "tiny" / "vae" / "last" / "model.safetensors").read_bytes()
    assert vae_a == (tmp_path / "habit1" / "tiny_long" / "vae" / "last" / "model.safetensors").read_bytes()


def test_a_flow_adopts_the_vae_of_a_given_checkpoint_with_the_same_vae_settings(
    data_root, tmp_path, monkeypatch, capsys, tiny_config
):
    """`--vae-from`: the flow of another configuration trains on the VAE of a checkpoint elsewhere (the
    shipped one, here a tiny stand-in), with its weights and statistics; other VAE settings are refused."""
    longer = lambda: dataclasses.replace(tiny_config().with_ablations("no_query_class"), name="tiny_long")
    other_vae = lambda: dataclasses.replace(
        tiny_config(), name="tiny_wide", vae=dataclasses.replace(tiny_config().vae, width=48)
    )
    for name, factory in (("tiny", tiny_config), ("tiny_long", longer), ("tiny_wide", other_vae)):
        monkeypatch.setitem(flowmaps.data.CONFIGS, name, factory)
    common = ["--habit", "1", "--data", str(data_root), "--threads", "1"]
    assert flowmaps.train_vae.main(common + ["--out", str(tmp_path / "shipped"), "--config", "tiny"]) == 0
    source = tmp_path / "shipped" / "habit1" / "tiny" / "vae" / "last"
    runs = ["--out", str(tmp_path / "runs"), "--vae-from", str(source)]
    assert flowmaps.train.main(common + runs + ["--config", "tiny_wide"]) == 2
    assert "config does not match: vae.width: checkpoint 32, expected 48" in capsys.readouterr().err
    assert flowmaps.train.main(common + runs + ["--config", "tiny_long"]) == 0
    assert f"adopted the VAE of {source}" in capsys.readouterr().out
    copy = tmp_path / "runs" / "habit1" / "tiny_long" / "vae" / "last"
    stored = json.loads((copy / "checkpoint.json").read_text())
    assert stored["info"]["adopted_from"] == str(source) and len(stored["info"]["adopted_model_sha256"]) == 64
    a, b = VAE(tiny_config().vae, 4), VAE(tiny_config().vae, 4)
    stats_a, stats_b = (
        load_checkpoint(source, {"vae": a}).latent_statistics,
        load_checkpoint(copy, {"vae": b}).latent_statistics,
    )
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
    assert torch.equal(stats_a.mean, stats_b.mean) and torch.equal(stats_a.std, stats_b.std)
    flow = load_checkpoint(tmp_path / "runs" / "habit1" / "tiny_long" / "flow" / "last", {"vae": b})
    assert flow.config.name == "tiny_long" and all(
        torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values())
    )  # trained on it, frozen
