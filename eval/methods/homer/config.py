"""HOMER's configuration (`HomerConfig`, stored in checkpoint.json) and the constants of its features."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from sim import catalog
from sim.homespec import MAX_TOKENS

PERIODS_MINUTES = (10, 30, 60, 180, 360, 720, 1440)  # HOMER's "sine_informed" context
WEEK_MINUTES = 7 * 1440
HORIZON_HOURS = 672  # sim.habits.T: four weeks of hourly steps
N_REC_CLASSES = len(catalog.RECEPTACLE_CLASSES)
N_OBJ_CLASSES = len(catalog.OBJECT_CLASSES)
N_ROOM_TYPES = len(catalog.ROOM_TYPES)
DEFAULT_STEPS = 6000
DEFAULT_BATCH = 64


@dataclass(frozen=True)
class HomerConfig:
    """Everything that fixes a HOMER model and its training run (stored in checkpoint.json)."""

    habit: int = 1
    kind: str = "homer"
    max_nodes: int = MAX_TOKENS
    hidden: int = 20
    room_features: bool = True
    week_features: bool = True
    horizon: str = "conditioned"
    steps: int = DEFAULT_STEPS
    batch_homes: int = DEFAULT_BATCH
    lr: float = 1e-3
    seed: int = 0

    @property
    def node_features(self) -> int:
        return N_REC_CLASSES + N_OBJ_CLASSES + (N_ROOM_TYPES if self.room_features else 0)

    @property
    def clock_features(self) -> int:
        return 2 * len(PERIODS_MINUTES) + (2 if self.week_features else 0)

    @property
    def context_len(self) -> int:
        return 2 * self.clock_features + 2

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(data: dict) -> HomerConfig:
        """Inverse of `to_dict`; a foreign config (FlowMaps, say) or a changed field list raises ValueError."""
        if not isinstance(data, dict) or data.get("kind") != "homer":
            raise ValueError("not a HOMER configuration (no kind = 'homer')")
        expected = {f.name for f in dataclasses.fields(HomerConfig)}
        if set(data) != expected:
            raise ValueError(
                f"config fields differ from HomerConfig: missing {sorted(expected - set(data))}, "
                f"unknown {sorted(set(data) - expected)}"
            )
        config = HomerConfig(**data)
        if config.horizon != "conditioned":
            raise ValueError(f"unknown horizon handling {config.horizon!r}")
        return config
