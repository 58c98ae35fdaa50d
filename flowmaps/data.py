"""From the data set to the model: samples -> `TrainingBatch`es, run folders, and the shared CLI
arguments of the training entry points (`python -m flowmaps.train_vae`, `python -m flowmaps.train`)."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path

from sim.dataset import HABIT_IDS, Sample, stream_samples

import numpy as np
import torch
from torch import Tensor

from flowmaps.configs import ABLATIONS, CONFIGS, FlowMapsConfig
from flowmaps.tokens import (
    NUM_OBJECT_CLASSES,
    OBJECT,
    T_MAX,
    SceneTokens,
    normalise_boxes,
    scene_from_arrays,
    scenes_from_arrays,
)

VALIDATION_BATCHES = 8
VALIDATION_BATCH_SIZE = 256


@dataclass
class TrainingBatch:
    """B training samples: the scene at tau, the queried object's class, tau_f, its normalised box at tau_f
    (`target_boxes`) and, where given, at tau (`query_boxes`, what `NetworkConfig.query_box` conditions on)
    and its index among its scene's tokens (`query_tokens`, whose context token `NetworkConfig.query_token`
    conditions on).

    `scene` holds one scene per sample, or, with `scene_index` [B] (long), fewer scenes that the
    samples share: sample k's scene is row scene_index[k] (the map encoder then runs once per scene).
    """

    scene: SceneTokens
    query_class: Tensor
    tau_f: Tensor
    target_boxes: Tensor
    scene_index: Tensor | None = None
    query_boxes: Tensor | None = None
    query_tokens: Tensor | None = None

    def __post_init__(self) -> None:
        batch = self.size
        given = tuple(name for name in ("scene_index", "query_tokens") if getattr(self, name) is not None)
        for name in ("query_class", "tau_f") + given:
            value = getattr(self, name)
            if tuple(value.shape) != (batch,) or value.dtype != torch.long:
                raise ValueError(
                    f"TrainingBatch.{name} must be a torch.long tensor of shape [B] = [{batch}]; "
                    f"got {value.dtype} {tuple(value.shape)}"
                )
        if self.scene_index is None and self.scene.batch_size != batch:
            raise ValueError(
                f"TrainingBatch has {self.scene.batch_size} scenes for {batch} samples; "
                f"give scene_index to share scenes"
            )
        if (
            self.scene_index is not None
            and batch
            and (int(self.scene_index.min()) < 0 or int(self.scene_index.max()) >= self.scene.batch_size)
        ):
            raise ValueError(f"TrainingBatch.scene_index must index the {self.scene.batch_size} scenes")
        if tuple(self.target_boxes.shape) != (batch, 6):
            raise ValueError(
                f"TrainingBatch.target_boxes must have shape [B, 6] = [{batch}, 6] (normalised, "
                f"see flowmaps.tokens.normalise_boxes); got {tuple(self.target_boxes.shape)}"
            )
        if self.query_boxes is not None and tuple(self.query_boxes.shape) != (batch, 6):
            raise ValueError(
                f"TrainingBatch.query_boxes must have shape [B, 6] = [{batch}, 6] (normalised); "
                f"got {tuple(self.query_boxes.shape)}"
            )
        if self.query_tokens is not None and batch:
            rows = self.scene_index if self.scene_index is not None else torch.arange(batch, device=self.tau_f.device)
            tokens = self.query_tokens.clamp(0, self.scene.boxes.shape[1] - 1)
            valid = (tokens == self.query_tokens) & (self.scene.type_flags[rows, tokens] == OBJECT)
            valid &= ~self.scene.padding_mask[rows, tokens]
            if not bool(valid.all()):
                bad = (~valid).nonzero().flatten().tolist()
                raise ValueError(
                    f"TrainingBatch.query_tokens must index an unpadded object token of each sample's scene "
                    f"(receptacles first, then objects); samples {bad} do not"
                )
        if batch and (int(self.query_class.min()) < 0 or int(self.query_class.max()) >= NUM_OBJECT_CLASSES):
            raise ValueError(f"TrainingBatch.query_class must be object class ids in [0, {NUM_OBJECT_CLASSES})")
        if batch and (int(self.tau_f.min()) < 0 or int(self.tau_f.max()) >= T_MAX):
            raise ValueError(f"TrainingBatch.tau_f must be hours in [0, {T_MAX})")

    @property
    def size(self) -> int:
        """B, the number of samples (not of scenes)."""
        return int(self.query_class.shape[0])

    def to(self, device: torch.device | str) -> TrainingBatch:
        return TrainingBatch(
            **{
                f.name: None if getattr(self, f.name) is None else getattr(self, f.name).to(device)
                for f in fields(self)
            }
        )


def scene_of(sample: Sample) -> SceneTokens:
    return scene_from_arrays(
        sample.receptacle_boxes, sample.receptacle_classes, sample.object_boxes, sample.object_classes, sample.tau
    )


def collate(samples: list[Sample], queries_per_scene: int = 1) -> TrainingBatch:
    """Stack samples: scene tokens at tau, the query's class, tau_f, its normalised boxes at tau_f and at
    tau, and its token's index (after the scene's receptacles).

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
    current = torch.from_numpy(np.stack([s.object_boxes[s.query] for s in samples]).astype(np.float64))
    return TrainingBatch(
        scene=scenes_from_arrays(
            [(s.receptacle_boxes, s.receptacle_classes, s.object_boxes, s.object_classes, s.tau) for s in scenes]
        ),
        query_class=torch.tensor([int(s.object_classes[s.query]) for s in samples], dtype=torch.long),
        tau_f=torch.tensor([s.tau_f for s in samples], dtype=torch.long),
        target_boxes=normalise_boxes(targets).float(),
        scene_index=(torch.arange(len(samples)) // queries_per_scene) if queries_per_scene > 1 else None,
        query_boxes=normalise_boxes(current).float(),
        query_tokens=torch.tensor([len(s.receptacle_classes) + s.query for s in samples], dtype=torch.long),
    )


def batches(
    root: Path,
    habit: int,
    split: str,
    batch_size: int,
    rng: np.random.Generator,
    queries_per_scene: int = 1,
    shard: tuple[int, int] = (0, 1),
) -> Iterator[TrainingBatch]:
    """Endless batches of `batch_size` samples; with `queries_per_scene` = Q, batch_size / Q scenes;
    `shard` = (rank, ranks): from that rank's share of the homes."""
    if batch_size % queries_per_scene:
        raise ValueError(f"batch size {batch_size} is not a multiple of queries_per_scene {queries_per_scene}")
    stream = stream_samples(root, habit, split, rng, queries_per_scene=queries_per_scene, shard=shard)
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
    p.add_argument("--habit", type=int, required=True, choices=HABIT_IDS, help="the habit whose data set trains it")
    p.add_argument("--config", default="cpu", choices=sorted(CONFIGS), help="the named configuration (default cpu)")
    p.add_argument(
        "--ablation", action="append", default=[], choices=ABLATIONS, help="turn on an ablation switch (repeatable)"
    )
    p.add_argument("--data", type=Path, default=Path("data"), help="data set root (python -m sim.dataset)")
    p.add_argument("--out", type=Path, default=Path("runs"), help="runs root; the run is <out>/habit<h>/<config>")
    p.add_argument("--seed", type=int, default=0, help="seed of the initialisation and the batches (default 0)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    p.add_argument(
        "--device",
        default="auto",
        choices=("auto", "cpu", "cuda"),
        help="auto: CUDA when available (bf16 autocast), else CPU; under torchrun each rank its local GPU",
    )
    p.add_argument("--steps", type=int, help="train this many steps instead of the configuration's (a short run)")
    p.add_argument("--no-resume", action="store_true", help="start afresh even if the run folder has a checkpoint")
    return p


def setup(args) -> tuple[FlowMapsConfig, torch.Generator]:
    """The configuration and the run's generator; sets args.device (a torch.device) and args.ranks (the
    data-parallel ranks of a torchrun launch, flowmaps.distributed). `--steps` shortens both schedules
    (the flow checks that its VAE was trained under the same one: pass the same --steps to both)."""
    from flowmaps.distributed import init_ranks, resolve_device

    torch.set_num_threads(args.threads)
    args.device = resolve_device(args.device)
    args.ranks = init_ranks(args.device)
    seed = args.seed + 7919 * args.ranks.rank  # each rank its own stream (rank 0: the single-process one)
    torch.manual_seed(seed)  # dropout draws from torch's global generator
    config = CONFIGS[args.config]().with_ablations(*args.ablation)
    if args.steps is not None:  # a short run: logs, checkpoints and validations at least every quarter of it

        def short(schedule):
            every = max(1, args.steps // 4)
            return dataclasses.replace(
                schedule,
                iterations=args.steps,
                checkpoint_every=min(schedule.checkpoint_every, every),
                validation_every=min(schedule.validation_every, every),
                log_every=min(schedule.log_every, every),
            )

        config = dataclasses.replace(
            config, vae_training=short(config.vae_training), flow_training=short(config.flow_training)
        )
    return config, torch.Generator(device=args.device).manual_seed(seed)
