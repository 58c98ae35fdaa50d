"""Exporting a training run to a shipped checkpoint (`python -m flowmaps.export`), after the training
entry points that make the run."""

import dataclasses
import json

from sim.dataset import stream_samples

import numpy as np
import torch

import flowmaps.configs
import flowmaps.data
from flowmaps import export, train_vae
from flowmaps import train as train_module
from flowmaps.checkpoints import read_checkpoint_config
from flowmaps.configs import recipe_of
from flowmaps.predict import FlowMapsPredictor


def test_train_vae_train_and_export_end_to_end(data_root, tmp_path, monkeypatch, capsys, tiny_config):
    """The entry points in the order `make checkpoints` runs them: the shipped checkpoint holds the trained
    weights and samples."""
    monkeypatch.setitem(flowmaps.data.CONFIGS, "cpu", tiny_config)
    monkeypatch.setitem(flowmaps.data.CONFIGS, "tiny", tiny_config)
    common = ["--habit", "1", "--data", str(data_root), "--out", str(tmp_path), "--threads", "1"]
    assert train_module.main(common) == 2  # no VAE yet: a one-line error that says what to run
    assert "python -m flowmaps.train_vae --habit 1" in capsys.readouterr().err
    assert train_vae.main(common) == 0
    assert train_module.main(common) == 0
    # A retuned flow schedule (shared scenes) trains afresh on the same VAE.
    retuned = lambda: dataclasses.replace(
        tiny_config(), flow_training=dataclasses.replace(tiny_config().flow_training, iterations=6, queries_per_scene=4)
    )
    monkeypatch.setitem(flowmaps.data.CONFIGS, "tiny", retuned)
    assert train_module.main(common[:2] + ["--config", "tiny", "--no-resume"] + common[2:]) == 0
    assert read_checkpoint_config(tmp_path / "habit1" / "tiny" / "flow" / "last").flow_training.queries_per_scene == 4
    monkeypatch.setitem(flowmaps.data.CONFIGS, "tiny", tiny_config)
    assert train_module.main(common[:2] + ["--config", "tiny", "--no-resume"] + common[2:]) == 0
    assert (
        export.main(
            [
                "--habit",
                "1",
                "--config",
                "tiny",
                "--runs",
                str(tmp_path),
                "--data",
                str(data_root),
                "--out",
                str(tmp_path / "shipped"),
            ]
        )
        == 0
    )
    shipped = tmp_path / "shipped" / "habit1" / "tiny"
    info = json.loads((shipped / "checkpoint.json").read_text())["info"]
    assert info["training_steps"] == {"vae": 20, "flow": 20} and info["dataset"]["train_homes"] == 2
    assert (
        set(info["validation"]) == {"vae", "network"}
        and (tmp_path / "shipped" / "habit1" / "freq_prior.json").is_file()
    )
    trained = FlowMapsPredictor.from_checkpoint(tmp_path / "habit1" / "tiny" / "flow" / "last")
    predictor = FlowMapsPredictor.from_checkpoint(shipped)
    for a, b in zip(trained.network.parameters(), predictor.network.parameters()):
        assert torch.allclose(a.detach(), b.detach(), atol=1e-3 * (1 + float(a.detach().abs().max())))
    sample = next(stream_samples(data_root, 1, "val", np.random.default_rng(3)))
    boxes = predictor.sample_boxes(
        flowmaps.data.scene_of(sample),
        torch.tensor([int(sample.object_classes[0])]),
        torch.tensor([sample.tau_f]),
        8,
        torch.Generator().manual_seed(0),
    )
    assert boxes.shape == (1, 8, 6) and torch.isfinite(boxes).all()
    # A trial shipped under the name of the recipe it equals; refused where the recipes differ.
    monkeypatch.setitem(flowmaps.data.CONFIGS, "equal", lambda: dataclasses.replace(tiny_config(), name="equal"))
    monkeypatch.setitem(
        flowmaps.data.CONFIGS,
        "other",
        lambda: dataclasses.replace(tiny_config(), name="other", rest_on_surfaces=not tiny_config().rest_on_surfaces),
    )
    ship = ["--habit", "1", "--config", "tiny", "--runs", str(tmp_path), "--data", str(data_root)]
    assert export.main([*ship, "--out", str(tmp_path / "as"), "--as", "equal"]) == 0
    renamed = tmp_path / "as" / "habit1" / "equal"
    assert read_checkpoint_config(renamed).name == "equal" and not (tmp_path / "as" / "habit1" / "tiny").exists()
    assert json.loads((renamed / "checkpoint.json").read_text())["info"]["trained_as"] == "tiny"
    capsys.readouterr()
    assert export.main([*ship, "--out", str(tmp_path / "refused"), "--as", "other"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "differ in rest_on_surfaces" in error and not (tmp_path / "refused").exists()
    # A recipe shipped under another configuration's name (as habit 1's `cpu_long` is under `cpu`) goes as it.
    monkeypatch.setitem(flowmaps.configs.SHIPPED_RECIPES, "other", ("tiny",))
    assert export.main([*ship, "--out", str(tmp_path / "shipped_as"), "--as", "other"]) == 0
    held = read_checkpoint_config(tmp_path / "shipped_as" / "habit1" / "other")
    assert held.name == "other" and recipe_of(held) == "tiny"
