"""An ObjNav episode as data: `EpisodeSpec` (what is run) and `EpisodeResult` (its outcome), whose
`to_row` is the episode's line in `episodes.jsonl` and its log's /episode/outcome message; and the rule
by which a row or record names its split (`split_entry`, `split_of`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

DEFAULT_SPLIT = "minival"


def split_entry(split: str) -> dict:
    """What a row records of its split: {"split": split}, and nothing for minival, so that a row without a
    split is minival's (the default run's rows keep their bytes)."""
    return {} if split == DEFAULT_SPLIT else {"split": split}


def split_of(record: Mapping) -> str:
    """The split of a row, a run's key or a record: its "split", minival where it names none."""
    return record.get("split", DEFAULT_SPLIT)


@dataclass(frozen=True)
class EpisodeSpec:
    index: int
    habit: int
    home_seed: int
    target: int  # object index
    tau: int
    tau_f: int
    start: tuple[float, float, float]
    split: str = DEFAULT_SPLIT  # the split the home is of (sim.dataset.EVALUATION_SPLITS)


@dataclass
class EpisodeResult:
    spec: EpisodeSpec
    method: str
    target_class: str
    found_depth: int | None
    steps: int
    path_length: float
    shortest_path: float
    failure: str | None  # None (found), "mode_exhaustion" or "step_budget"
    goals_visited: int
    wall_time_s: float
    mcap: str | None = None
    # The ranked goals (the online planners': those asked for), best first: rank, point [x, y, z], mass,
    # receptacle (the method's, else the one whose top is nearest) and whether the robot went there.
    goals: list = field(default_factory=list)
    notes: dict = field(default_factory=dict)  # the method's notes on the episode (an LLM's prompt, reply, repairs)

    def to_row(self) -> dict:
        row = asdict(self)
        spec = row.pop("spec")
        row.update({k: v for k, v in spec.items() if k != "split"}, **split_entry(spec["split"]))
        return row
