import dataclasses
import json

import numpy as np
import pytest
import torch

import flowmaps.data
from flowmaps import export
from flowmaps import train as train_module
from flowmaps import train_vae
from flowmaps.checkpoints import read_checkpoint_config
from flowmaps.data import collate
from flowmaps.predict import FlowMapsPredictor
from flowmaps.tokens import denormalise_boxes
from flowmaps_fixtures import tiny_config
from sim.dataset import build, stream_samples


@pytest.fixture(scope="module")
def data_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    build(root, 1, n_train=3, n_val=2)
    return root


def test_collate_keeps_the_sample(data_root):
    samples = [s for s, _ in zip(stream_samples(data_root, 1, "train", np.random.default_rng(0)), range(5))]
    batch = collate(samples)
    assert batch.scene.batch_size == 5
    assert torch.allclose(denormalise_boxes(batch.target_boxes.double()),
                          torch.tensor(np.stack([s.target_box for s in samples]), dtype=torch.float64), atol=1e-4)
    assert batch.tau_f.tolist() == [s.tau_f for s in samples]
    n_rec = len(samples[0].receptacle_classes)
    assert (batch.scene.type_flags[0, :n_rec] == 0).all() and (batch.scene.type_flags[0, n_rec] == 1)


def test_collate_tokenises_a_shared_scene_once(data_root):
    stream = stream_samples(data_root, 1, "train", np.random.default_rng(1), queries_per_scene=3)
    samples = [next(stream) for _ in range(6)]
    batch = collate(samples, queries_per_scene=3)
    assert batch.size == 6 and batch.scene.batch_size == 2 and batch.scene_index.tolist() == [0, 0, 0, 1, 1, 1]
    alone = collate(samples)
    assert torch.equal(alone.scene.boxes[3], batch.scene.boxes[1]) and torch.equal(alone.tau_f, batch.tau_f)
    with pytest.raises(ValueError, match="do not split into scenes of 4"):
        collate(samples, queries_per_scene=4)
    with pytest.raises(ValueError, match="sample 1 does not share the scene of sample 0"):
        collate(samples[2:6], queries_per_scene=2)
    assert next(flowmaps.data.batches(data_root, 1, "train", 6, np.random.default_rng(1), 3)).scene.batch_size == 2


def test_training_entry_points_end_to_end(data_root, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(flowmaps.data.CONFIGS, "cpu", tiny_config)
    monkeypatch.setitem(flowmaps.data.CONFIGS, "tiny", tiny_config)
    common = ["--habit", "1", "--data", str(data_root), "--out", str(tmp_path), "--threads", "1"]
    assert train_module.main(common) == 2  # no VAE yet: a one-line error that says what to run
    assert "python -m flowmaps.train_vae --habit 1" in capsys.readouterr().err
    assert train_vae.main(common) == 0
    assert train_module.main(common) == 0
    # A retuned flow schedule (shared scenes) trains afresh on the same VAE.
    retuned = lambda: dataclasses.replace(tiny_config(), flow_training=dataclasses.replace(
        tiny_config().flow_training, iterations=6, queries_per_scene=4))
    monkeypatch.setitem(flowmaps.data.CONFIGS, "tiny", retuned)
    assert train_module.main(common[:2] + ["--config", "tiny", "--no-resume"] + common[2:]) == 0
    assert read_checkpoint_config(tmp_path / "habit1" / "tiny" / "flow" / "last").flow_training.queries_per_scene == 4
    monkeypatch.setitem(flowmaps.data.CONFIGS, "tiny", tiny_config)
    assert train_module.main(common[:2] + ["--config", "tiny", "--no-resume"] + common[2:]) == 0
    assert export.main(["--habit", "1", "--config", "tiny", "--runs", str(tmp_path), "--data", str(data_root),
                        "--out", str(tmp_path / "shipped")]) == 0
    shipped = tmp_path / "shipped" / "habit1" / "tiny"
    info = json.loads((shipped / "checkpoint.json").read_text())["info"]
    assert info["training_steps"] == {"vae": 20, "flow": 20} and info["dataset"]["train_homes"] == 3
    assert set(info["validation"]) == {"vae", "network"} and (tmp_path / "shipped" / "habit1" / "freq_prior.json").is_file()
    trained = FlowMapsPredictor.from_checkpoint(tmp_path / "habit1" / "tiny" / "flow" / "last")
    predictor = FlowMapsPredictor.from_checkpoint(shipped)
    for a, b in zip(trained.network.parameters(), predictor.network.parameters()):
        assert torch.allclose(a.detach(), b.detach(), atol=1e-3 * (1 + float(a.detach().abs().max())))
    sample = next(stream_samples(data_root, 1, "val", np.random.default_rng(3)))
    boxes = predictor.sample_boxes(flowmaps.data.scene_of(sample), torch.tensor([int(sample.object_classes[0])]),
                                   torch.tensor([sample.tau_f]), 8, torch.Generator().manual_seed(0))
    assert boxes.shape == (1, 8, 6) and torch.isfinite(boxes).all()


def test_missing_data_is_one_line(tmp_path, capsys):
    assert train_vae.main(["--habit", "2", "--data", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    assert "python -m sim.dataset --habit 2" in capsys.readouterr().err


def test_a_configuration_with_the_same_vae_settings_reuses_the_trained_vae(data_root, tmp_path, monkeypatch, capsys):
    """A longer flow schedule with another time encoding and an ablation after `cpu`: the flow trains on
    the VAE already there, without retraining it."""
    longer = lambda: dataclasses.replace(tiny_config(time_encoding="clock").with_ablations("no_query_class"),
                                         name="tiny_long", flow_training=dataclasses.replace(
        tiny_config().flow_training, iterations=30))
    other_vae = lambda: dataclasses.replace(tiny_config(), name="tiny_wide",
                                            vae=dataclasses.replace(tiny_config().vae, width=48))
    for name, factory in (("tiny", tiny_config), ("tiny_long", longer), ("tiny_wide", other_vae)):
        monkeypatch.setitem(flowmaps.data.CONFIGS, name, factory)
    common = ["--habit", "1", "--data", str(data_root), "--out", str(tmp_path), "--threads", "1"]
    assert train_vae.main(common + ["--config", "tiny"]) == 0
    assert train_module.main(common + ["--config", "tiny_wide"]) == 2  # its VAE differs: train it first
    assert "python -m flowmaps.train_vae --habit 1 --config tiny_wide" in capsys.readouterr().err
    assert train_module.main(common + ["--config", "tiny_long"]) == 0
    assert "reusing the VAE of" in capsys.readouterr().out
    adopted = read_checkpoint_config(tmp_path / "habit1" / "tiny_long" / "vae" / "last")
    assert adopted == tiny_config()  # the copy says where it came from
    flow = json.loads((tmp_path / "habit1" / "tiny_long" / "flow" / "last" / "checkpoint.json").read_text())
    assert flow["step"] == 30 and flow["config"]["name"] == "tiny_long"
    vae_a = (tmp_path / "habit1" / "tiny" / "vae" / "last" / "model.safetensors").read_bytes()
    assert vae_a == (tmp_path / "habit1" / "tiny_long" / "vae" / "last" / "model.safetensors").read_bytes()
