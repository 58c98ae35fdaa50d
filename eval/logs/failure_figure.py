"""A run's failure figure: how its episodes ended, as a two-stage Sankey diagram from the episode rows.

All episodes (left) split into found and not found (middle), and those into found at depth 1, 2-5 or
6-10 (greens) and mode exhaustion or step budget (reds) on the right. Band heights are shares of the
episodes; every outcome keeps a minimum visible height and its label, so a handful of episodes still
shows. Shares under 1 % read with one decimal ("0.5 %"), larger ones as whole percents.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FOUND_COLORS = ("#1b7837", "#5aae61", "#a6dba0")  # found @1, @2-5, @6-10
FAILED_COLORS = ("#b2182b", "#ef8a62")  # mode exhaustion, step budget
FOUND_TOTAL, FAILED_TOTAL, ALL_COLOR = "#2f8f46", "#c0392b", "#7f8c9a"
_MIN_HEIGHT = 0.012  # a visible band for an outcome of a few episodes (share of the total height)
_GAP = 0.03  # between the blocks of a column (share of the total height)
_COLUMNS = (0.0, 0.42, 0.84)  # x of the three columns' left edges
_WIDTH = 0.06  # the columns' block width


def share_text(count: int, total: int) -> str:
    """'317 (50.7 %)'-style count and share: one decimal under 10 %, whole percents above; never '0 %'."""
    share = 100.0 * count / total if total else 0.0
    if 0 < share < 0.1:
        return f"{count} (<0.1 %)"
    return f"{count} ({share:.1f} %)" if share < 10 else f"{count} ({share:.0f} %)"


def outcome_counts(rows) -> dict[str, int]:
    """Episodes by how they ended, in the figure's order."""
    return {
        "found @1": sum(r["found_depth"] == 1 for r in rows),
        "found @2-5": sum(r["found_depth"] is not None and 2 <= r["found_depth"] <= 5 for r in rows),
        "found @6-10": sum(r["found_depth"] is not None and r["found_depth"] >= 6 for r in rows),
        "mode exhaustion": sum(r["found_depth"] is None and r["failure"] == "mode_exhaustion" for r in rows),
        "step budget": sum(r["found_depth"] is None and r["failure"] == "step_budget" for r in rows),
    }


def _stack(heights: list[float], top: float, gap: float) -> list[tuple[float, float]]:
    """(top, bottom) of blocks stacked downwards from `top`, `gap` apart."""
    spans = []
    for h in heights:
        spans.append((top, top - h))
        top -= h + gap
    return spans


def _band(ax, x0: float, span0: tuple[float, float], x1: float, span1: tuple[float, float], color) -> None:
    """A smooth band from the right edge x0 of one block (span0 = top, bottom) to the left edge x1 of another."""
    s = np.linspace(0.0, 1.0, 40)
    ease = 3 * s**2 - 2 * s**3  # a smooth S from 0 to 1
    xs = x0 + (x1 - x0) * s
    top = span0[0] + (span1[0] - span0[0]) * ease
    bottom = span0[1] + (span1[1] - span0[1]) * ease
    ax.fill_between(xs, bottom, top, color=color, alpha=0.45, linewidth=0)


def failure_figure(rows, path: Path, title: str) -> None:
    """Sankey decomposition: episodes -> found / not found -> found at depth 1 / 2-5 / 6-10, mode
    exhaustion, step budget; written to `path` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(rows)
    counts = outcome_counts(rows)
    found = {k: v for k, v in counts.items() if k.startswith("found")}
    failed = {k: v for k, v in counts.items() if not k.startswith("found")}
    n_found, n_failed = sum(found.values()), sum(failed.values())
    fig, ax = plt.subplots(figsize=(8.0, 4.8))
    ax.set_axis_off()
    ax.set_xlim(-0.02, 1.25)
    ax.set_ylim(-0.08, 1.1)
    if n == 0:
        ax.text(0.5, 0.5, "no episodes", ha="center", va="center", fontsize=11)
    else:
        # Right column: every outcome that occurred, at least `_MIN_HEIGHT` high, found ones on top, then a
        # wider gap, then the failures; the middle blocks (found, not found) are the sums of their leaves,
        # centred on them, and the left block is all episodes: bands meet their blocks edge to edge.
        groups = [
            ("found", n_found, FOUND_TOTAL, [(k, v, c) for (k, v), c in zip(found.items(), FOUND_COLORS) if v]),
            ("not found", n_failed, FAILED_TOTAL, [(k, v, c) for (k, v), c in zip(failed.items(), FAILED_COLORS) if v]),
        ]
        groups = [g for g in groups if g[1]]
        leaves = [leaf for *_, members in groups for leaf in members]
        heights = {k: max(v / n, _MIN_HEIGHT) for k, v, _ in leaves}
        room = 1.0 - _GAP / 2 * (len(leaves) - len(groups)) - _GAP * 2 * (len(groups) - 1)
        heights = {k: h * room / sum(heights.values()) for k, h in heights.items()}
        x_left, x_mid, x_right = _COLUMNS
        top, leaf_spans, middle_spans = 1.0, {}, []
        for _, _, _, members in groups:
            spans = _stack([heights[name] for name, _, _ in members], top, _GAP / 2)
            leaf_spans.update({name: span for (name, _, _), span in zip(members, spans)})
            centre, total = (spans[0][0] + spans[-1][1]) / 2, sum(heights[name] for name, _, _ in members)
            middle_spans.append((centre + total / 2, centre - total / 2))
            top = spans[-1][1] - 2 * _GAP
        total = sum(t - b for t, b in middle_spans)
        left_top = 0.5 + total / 2
        ax.add_patch(plt.Rectangle((x_left, left_top - total), _WIDTH, total, color=ALL_COLOR, lw=0))
        ax.text(x_left, left_top + 0.015, f"{n} episodes", ha="left", va="bottom", fontsize=10, fontweight="bold")
        offset = left_top
        for (name, count, color, members), (m_top, m_bottom) in zip(groups, middle_spans):
            height = m_top - m_bottom
            _band(ax, x_left + _WIDTH, (offset, offset - height), x_mid, (m_top, m_bottom), color)
            offset -= height
            ax.add_patch(plt.Rectangle((x_mid, m_bottom), _WIDTH, height, color=color, lw=0))
            ax.text(
                x_mid + _WIDTH / 2,
                m_top + 0.015 if name == "found" else m_bottom - 0.015,
                f"{name}: {share_text(count, n)}",
                ha="center",
                va="bottom" if name == "found" else "top",
                fontsize=9.5,
                fontweight="bold",
                color=color,
            )
            inner = m_top
            for label, leaf_count, leaf_color in members:
                span = leaf_spans[label]
                h = span[0] - span[1]
                _band(ax, x_mid + _WIDTH, (inner, inner - h), x_right, span, leaf_color)
                inner -= h
                ax.add_patch(plt.Rectangle((x_right, span[1]), _WIDTH, h, color=leaf_color, lw=0))
                ax.text(
                    x_right + _WIDTH + 0.015,
                    (span[0] + span[1]) / 2,
                    f"{label}: {share_text(leaf_count, n)}",
                    ha="left",
                    va="center",
                    fontsize=9.5,
                    color=color,
                )
    ax.set_title(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
