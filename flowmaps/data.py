"""From the data set to the model: samples -> `TrainingBatch`es, run folders, and the shared CLI
arguments of the training entry points (`python -m flowmaps.train_vae`, `python -m flowmaps.train`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Iterator

import numpy as np
import torch

from flowmaps.configs import ABLATIONS, CONFIGS, FlowMapsConfig
from flowmaps.tokens import SceneTokens, normalise_boxes, scene_from_arrays, scenes_from_arrays
from flowmaps.train import TrainingBatch
from sim.dataset import HABIT_IDS, Sample, stream_samples

VALIDATION_BATCHES = 8
VALIDATION_BATCH_SIZE = 256


def scene_of(sample: Sample) -> SceneTokens:
    return scene_from_arrays(sample.receptacle_boxes, sample.receptacle_classes, sample.object_boxes,
                             sample.object_classes, sample.tau)


def collate(samples: list[Sample], queries_per_scene: int = 1) -> TrainingBatch:
    """Stack samples: scene tokens at tau, the query's class, tau_f and its normalised box at tau_f.

    With `queries_per_scene` = Q > 1, samples come in runs of Q that share a scene (as
    `stream_samples(..., queries_per_scene=Q)` yields them): each scene is tokenised once and the
    batch's `scene_index` maps every sample to it."""
    if len(samples) % queries_per_scene:
        raise ValueError(f"{len(samples)} samples do not split into scenes of {queries_per_scene} queries")
    scenes = samples[::queries_per_scene]
    for k, s in enumerate(samples):
        shared = scenes[k // queries_per_scene]
        same_boxes = s.object_boxes is shared.object_boxes or np.array_equal(s.object_boxes, shared.object_boxes)
        if s.tau != shared.tau or not same_boxes:
            raise ValueError(f"sample {k} does not share the scene of sample {k - k % queries_per_scene}")
    targets = torch.from_numpy(np.stack([s.target_box for s in samples]).astype(np.float64))
    return TrainingBatch(
        scene=scenes_from_arrays([(s.receptacle_boxes, s.receptacle_classes, s.object_boxes, s.object_classes, s.tau)
                                  for s in scenes]),
        query_class=torch.tensor([int(s.object_classes[s.query]) for s in samples], dtype=torch.long),
        tau_f=torch.tensor([s.tau_f for s in samples], dtype=torch.long),
        target_boxes=normalise_boxes(targets).float(),
        scene_index=(torch.arange(len(samples)) // queries_per_scene) if queries_per_scene > 1 else None,
    )


def batches(root: Path, habit: int, split: str, batch_size: int, rng: np.random.Generator,
            queries_per_scene: int = 1) -> Iterator[TrainingBatch]:
    """Endless batches of `batch_size` samples; with `queries_per_scene` = Q, batch_size / Q scenes."""
    if batch_size % queries_per_scene:
        raise ValueError(f"batch size {batch_size} is not a multiple of queries_per_scene {queries_per_scene}")
    stream = stream_samples(root, habit, split, rng, queries_per_scene=queries_per_scene)
    while True:
        yield collate([next(stream) for _ in range(batch_size)], queries_per_scene)


def fixed_batches(root: Path, habit: int, split: str, batch_size: int, n: int, seed: int) -> list[TrainingBatch]:
    """The same `n` batches every call (validation losses comparable across steps)."""
    source = batches(root, habit, split, batch_size, np.random.default_rng(seed))
    return [next(source) for _ in range(n)]


def run_dir(out: Path, habit: int, config: FlowMapsConfig) -> Path:
    return Path(out) / f"habit{habit}" / config.name


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--habit", type=int, required=True, choices=HABIT_IDS)
    p.add_argument("--config", default="cpu", choices=sorted(CONFIGS))
    p.add_argument("--ablation", action="append", default=[], choices=ABLATIONS,
                   help="turn on an ablation switch (repeatable)")
    p.add_argument("--data", type=Path, default=Path("data"), help="data set root (python -m sim.dataset)")
    p.add_argument("--out", type=Path, default=Path("runs"), help="runs root; the run is <out>/habit<h>/<config>")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-resume", action="store_true", help="start afresh even if the run folder has a checkpoint")
    return p


def setup(args) -> tuple[FlowMapsConfig, torch.Generator]:
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)  # dropout draws from torch's global generator
    config = CONFIGS[args.config]().with_ablations(*args.ablation)
    return config, torch.Generator().manual_seed(args.seed)
