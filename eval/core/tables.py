"""Markdown tables of results: one writer, and the cells of the two protocols' tables."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

DISTRIBUTIONAL_COLUMNS = ("minFDE", "Rec@1", "Density", "Coverage", "TV", "JS")
# Beside the paper's: minFDE with the first K of the 50 samples, and the belief over receptacles scored on the
# true one at tau_f (log-loss in nats, Brier).
BELIEF_COLUMNS = ("minFDE@1", "minFDE@5", "minFDE@10", "LogLoss", "Brier")
OBJNAV_COLUMNS = ("SR@1", "SR@5", "SR@10", "mSR", "SPL@1", "SPL@5", "SPL@10", "mSPL", "path_length_m", "steps")
_OBJNAV_RATES = ("SR", "mSR", "SPL", "mSPL")  # shares, shown in %


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A GitHub markdown table: the header, the separator, one line per row of cells (no trailing newline)."""
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def distributional_cells(values: dict) -> list[str]:
    """minFDE ... JS to three decimals; blank where a method has no value (point predictors' shape metrics)."""
    return [f"{values[c]:.3f}" if c in values else "" for c in DISTRIBUTIONAL_COLUMNS]


def belief_cells(values: dict) -> list[str]:
    return [f"{values[c]:.3f}" if c in values else "" for c in BELIEF_COLUMNS]


def objnav_cells(summary: dict) -> list[str]:
    """SR and SPL in %, path length in metres and steps, to one decimal."""
    return [f"{100 * summary[c]:.1f}" if c.startswith(_OBJNAV_RATES) else f"{summary[c]:.1f}" for c in OBJNAV_COLUMNS]
