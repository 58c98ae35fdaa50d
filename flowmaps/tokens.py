"""A scene as the model sees it: up to S = 32 box tokens (receptacles, then dynamic objects) and tau.

Boxes are `(cx, cy, cz, sx, sy, sz)` in metres. Inside the model they are normalised:

    centre:  c_n = (c - c_min) / (c_max - c_min),                  [c_min, c_max] = [-0.5, 34.0] m
    size:    s_n = (log(s + eps) - log(eps)) / LOG_SIZE_RANGE,     eps = 1e-4

LOG_SIZE_RANGE = log(MAX_SIZE + eps) - log(eps) with MAX_SIZE = 4.0 m, so every size in (0, 4] m maps
into (0, 1] and the VAE's sigmoid box head can reach it. The paper divides by the observed log-size
range of its data; a constant keeps the map independent of the data split. The catalog's largest piece
is a 2.81 m dining table; 4 m leaves room for counters built from several modules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import torch
from torch import Tensor

MAX_TOKENS = 32
NUM_RECEPTACLE_CLASSES = 17
NUM_OBJECT_CLASSES = 41
T_MAX = 672  # hours in the four-week horizon
RECEPTACLE, OBJECT = 0, 1  # type flags

CENTRE_MIN, CENTRE_MAX = -0.5, 34.0
SIZE_EPS = 1e-4
MAX_SIZE = 4.0
LOG_SIZE_RANGE = math.log(MAX_SIZE + SIZE_EPS) - math.log(SIZE_EPS)


def normalise_boxes(boxes: Tensor) -> Tensor:
    """Metric boxes [..., 6] -> normalised boxes [..., 6] (centres and log-sizes in [0, 1])."""
    _check_last_dim(boxes, "boxes")
    centre = (boxes[..., :3] - CENTRE_MIN) / (CENTRE_MAX - CENTRE_MIN)
    size = (torch.log(boxes[..., 3:] + SIZE_EPS) - math.log(SIZE_EPS)) / LOG_SIZE_RANGE
    return torch.cat([centre, size], dim=-1)


def denormalise_boxes(normalised: Tensor) -> Tensor:
    """Normalised boxes [..., 6] -> metric boxes [..., 6]; the exact inverse of `normalise_boxes`."""
    _check_last_dim(normalised, "normalised boxes")
    centre = normalised[..., :3] * (CENTRE_MAX - CENTRE_MIN) + CENTRE_MIN
    size = torch.exp(normalised[..., 3:] * LOG_SIZE_RANGE + math.log(SIZE_EPS)) - SIZE_EPS
    return torch.cat([centre, size], dim=-1)


def _check_last_dim(boxes: Tensor, name: str) -> None:
    if boxes.shape[-1:] != (6,):
        raise ValueError(
            f"{name} must end in a dimension of 6 (cx, cy, cz, sx, sy, sz); got shape {tuple(boxes.shape)}"
        )


@dataclass
class SceneTokens:
    """A batch of B scenes padded to S tokens; `boxes` are normalised (see the module docstring).

    boxes [B, S, 6] float; class_ids [B, S] long (receptacle ids for type 0, object ids for type 1,
    0 on padding); type_flags [B, S] long (RECEPTACLE or OBJECT); padding_mask [B, S] bool
    (True = padding, ignored); tau [B] long, the hour the scene was observed.
    """

    boxes: Tensor
    class_ids: Tensor
    type_flags: Tensor
    padding_mask: Tensor
    tau: Tensor

    def __post_init__(self) -> None:
        if self.boxes.dim() != 3 or self.boxes.shape[-1] != 6:
            raise ValueError(
                f"SceneTokens.boxes must have shape [B, S, 6]; got {tuple(self.boxes.shape)}. "
                "Build one scene with scene_from_arrays() and batch with SceneTokens.cat()."
            )
        batch, tokens = self.boxes.shape[:2]
        if tokens > MAX_TOKENS:
            raise ValueError(f"a scene holds at most {MAX_TOKENS} tokens; got {tokens}")
        for name in ("class_ids", "type_flags", "padding_mask"):
            value = getattr(self, name)
            if tuple(value.shape) != (batch, tokens):
                raise ValueError(
                    f"SceneTokens.{name} must have shape [B, S] = [{batch}, {tokens}] "
                    f"to match boxes; got {tuple(value.shape)}"
                )
        if tuple(self.tau.shape) != (batch,):
            raise ValueError(f"SceneTokens.tau must have shape [B] = [{batch}]; got {tuple(self.tau.shape)}")
        if self.padding_mask.dtype != torch.bool:
            raise ValueError(f"SceneTokens.padding_mask must be bool (True = padding); got {self.padding_mask.dtype}")
        if self.boxes.dtype not in (torch.float32, torch.float64):
            raise ValueError(f"SceneTokens.boxes must be float32 or float64; got {self.boxes.dtype}")
        for name in ("class_ids", "type_flags", "tau"):
            if getattr(self, name).dtype != torch.long:
                raise ValueError(f"SceneTokens.{name} must be torch.long; got {getattr(self, name).dtype}")
        if bool(self.padding_mask.all(dim=1).any()):
            raise ValueError(
                "every scene needs at least one unpadded token; "
                f"scenes {self.padding_mask.all(dim=1).nonzero().flatten().tolist()} are empty"
            )
        _check_range(self.tau, T_MAX, "tau (hour)")
        _check_range(self.type_flags, 2, "type flag")
        receptacles = self.type_flags == RECEPTACLE
        _check_range(self.class_ids[receptacles], NUM_RECEPTACLE_CLASSES, "receptacle class id")
        _check_range(self.class_ids[~receptacles], NUM_OBJECT_CLASSES, "object class id")

    @property
    def batch_size(self) -> int:
        return self.boxes.shape[0]

    def index(self, indices: Tensor) -> SceneTokens:
        """The scenes at `indices` (repeats allowed), as a new batch."""
        return SceneTokens(**{f.name: getattr(self, f.name)[indices] for f in fields(self)})

    def to(self, device: torch.device | str) -> SceneTokens:
        return SceneTokens(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})

    @staticmethod
    def cat(scenes: list[SceneTokens]) -> SceneTokens:
        """Concatenate batches along B; all must be padded to the same S."""
        lengths = {scene.boxes.shape[1] for scene in scenes}
        if len(lengths) != 1:
            raise ValueError(
                f"scenes padded to different lengths {sorted(lengths)}; build them with the same max_tokens"
            )
        return SceneTokens(**{f.name: torch.cat([getattr(s, f.name) for s in scenes]) for f in fields(SceneTokens)})


def object_token_indices(scene: SceneTokens, objects: Tensor) -> Tensor:
    """Token indices [Q] (long) of objects [Q], indices among a one-scene batch's objects in the order
    `scene_from_arrays` was given them; a ValueError for an index the scene has no object at."""
    if scene.batch_size != 1 or objects.dim() != 1:
        raise ValueError(
            f"object_token_indices takes one scene and objects [Q]; got {scene.batch_size} scenes and objects "
            f"{tuple(objects.shape)}"
        )
    positions = ((scene.type_flags[0] == OBJECT) & ~scene.padding_mask[0]).nonzero().flatten()
    objects = objects.to(positions.device, torch.long)
    if objects.numel() and (int(objects.min()) < 0 or int(objects.max()) >= positions.numel()):
        raise ValueError(
            f"object indices must lie in [0, {positions.numel()}), the scene's objects; got {objects.tolist()}"
        )
    return positions[objects]


def _check_range(values: Tensor, upper: int, name: str) -> None:
    if values.numel() and (int(values.min()) < 0 or int(values.max()) >= upper):
        raise ValueError(f"{name} must lie in [0, {upper}); got values in [{int(values.min())}, {int(values.max())}]")


def scene_from_arrays(
    receptacle_boxes: np.ndarray,
    receptacle_classes: np.ndarray,
    object_boxes: np.ndarray,
    object_classes: np.ndarray,
    tau: int,
    max_tokens: int = MAX_TOKENS,
) -> SceneTokens:
    """One scene (B = 1) from metric boxes [N_rec, 6], [N_obj, 6] and their class ids, padded to max_tokens."""
    return scenes_from_arrays([(receptacle_boxes, receptacle_classes, object_boxes, object_classes, tau)], max_tokens)


def scenes_from_arrays(scenes, max_tokens: int = MAX_TOKENS) -> SceneTokens:
    """B scenes, each (receptacle_boxes, receptacle_classes, object_boxes, object_classes, tau), in one batch."""
    rows = [_padded_scene(*scene[:4], max_tokens) for scene in scenes]
    boxes, class_ids, type_flags, padding_mask = (np.stack(column) for column in zip(*rows))
    normalised = normalise_boxes(torch.from_numpy(boxes)).float()
    normalised[torch.from_numpy(padding_mask)] = 0.0
    return SceneTokens(
        boxes=normalised,
        class_ids=torch.from_numpy(class_ids),
        type_flags=torch.from_numpy(type_flags),
        padding_mask=torch.from_numpy(padding_mask),
        tau=torch.tensor([int(scene[4]) for scene in scenes], dtype=torch.long),
    )


def _padded_scene(receptacle_boxes, receptacle_classes, object_boxes, object_classes, max_tokens: int):
    """Metric boxes [S, 6], class ids, type flags and padding mask of one scene, as numpy arrays."""
    receptacle_boxes = np.asarray(receptacle_boxes, dtype=np.float64).reshape(-1, 6)
    object_boxes = np.asarray(object_boxes, dtype=np.float64).reshape(-1, 6)
    receptacle_classes = np.asarray(receptacle_classes, dtype=np.int64).reshape(-1)
    object_classes = np.asarray(object_classes, dtype=np.int64).reshape(-1)
    if len(receptacle_classes) != len(receptacle_boxes) or len(object_classes) != len(object_boxes):
        raise ValueError(
            f"one class id per box: {len(receptacle_boxes)} receptacle boxes with "
            f"{len(receptacle_classes)} ids, {len(object_boxes)} object boxes with "
            f"{len(object_classes)} ids"
        )
    n_real = len(receptacle_boxes) + len(object_boxes)
    if n_real > max_tokens:
        raise ValueError(
            f"{len(receptacle_boxes)} receptacles + {len(object_boxes)} objects = {n_real} "
            f"tokens exceed max_tokens = {max_tokens}; drop receptacles or raise max_tokens"
        )
    if np.any(np.concatenate([receptacle_boxes, object_boxes])[:, 3:] <= 0):
        raise ValueError("box sizes must be positive (columns 3..5 are sx, sy, sz in metres)")
    boxes = np.ones((max_tokens, 6))  # padding: unit boxes, zeroed after normalisation
    boxes[:n_real] = np.concatenate([receptacle_boxes, object_boxes])
    class_ids = np.zeros(max_tokens, dtype=np.int64)
    class_ids[:n_real] = np.concatenate([receptacle_classes, object_classes])
    type_flags = np.full(max_tokens, RECEPTACLE, dtype=np.int64)
    type_flags[len(receptacle_boxes) : n_real] = OBJECT
    return boxes, class_ids, type_flags, np.arange(max_tokens) >= n_real
