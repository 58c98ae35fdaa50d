"""An ObjNav episode as data: `EpisodeSpec` (what is run) and `EpisodeResult` (its outcome), whose
`to_row` is the episode's line in `episodes.jsonl` and its log's /episode/outcome message."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field


@dataclass(frozen=True)
class EpisodeSpec:
    index: int
    habit: int
    home_seed: int
    target: int  # object index
    tau: int
    tau_f: int
    start: tuple[float, float, float]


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
        row.update(row.pop("spec"))
        return row
