"""Every checkpoint shipped under checkpoints/ matches the code's configuration of its name and samples."""

from pathlib import Path

import numpy as np
import pytest
import torch

from flowmaps.checkpoints import read_checkpoint_config
from flowmaps.configs import CONFIGS
from flowmaps.predict import FlowMapsPredictor
from flowmaps.tokens import scene_from_arrays
from sim import catalog
from sim.homes import generate_home

SHIPPED = sorted(p for p in (Path(__file__).resolve().parents[2] / "checkpoints").glob("habit*/*/checkpoint.json")
                 if p.parent.name in CONFIGS)  # FlowMaps configurations (habit<h>/homer etc. are other models)


def test_checkpoints_are_shipped():
    assert SHIPPED, "no checkpoint under checkpoints/ (python -m flowmaps.export --habit N writes one)"


@pytest.mark.parametrize("metadata", SHIPPED, ids=lambda p: f"{p.parent.parent.name}/{p.parent.name}")
def test_shipped_checkpoint_matches_its_config_and_samples(metadata):
    directory = metadata.parent
    config = read_checkpoint_config(directory)
    assert config == CONFIGS[directory.name](), f"{directory}: retrain or re-export; the {directory.name} config changed"
    assert (directory.parent / "freq_prior.json").is_file()
    assert sum(f.stat().st_size for f in directory.iterdir()) <= 10_000_000
    predictor = FlowMapsPredictor.from_checkpoint(directory)
    home = generate_home(1_000_000)
    boxes = np.array([[r.box[0], r.box[1], r.surface[4] + o.size[2] / 2, *o.size]
                      for r, o in zip(home.receptacles, home.objects)])
    scene = scene_from_arrays(home.receptacle_boxes(), [catalog.RECEPTACLE_ID[r.cls] for r in home.receptacles],
                              boxes, [catalog.OBJECT_ID[o.cls] for o in home.objects[:len(boxes)]], 10)
    classes = torch.tensor([catalog.OBJECT_ID[o.cls] for o in home.objects[:len(boxes)]])
    samples = predictor.sample_boxes(scene, classes, torch.full_like(classes, 200), 8, torch.Generator().manual_seed(0))
    assert samples.shape == (len(classes), 8, 6) and torch.isfinite(samples).all()
    assert (samples[..., 3:] > 0).all()
