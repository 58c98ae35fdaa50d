"""A run's failure figure: how its episodes ended (found at depth 1, 2-5 or 6-10, mode exhaustion, step
budget) as a Sankey diagram, from the episode rows."""

from __future__ import annotations

from pathlib import Path


def failure_figure(rows, path: Path, title: str) -> None:
    """Sankey-style decomposition: episodes -> found at depth 1 / 2-5 / 6-10, mode exhaustion, step budget."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.sankey import Sankey

    n = len(rows)
    parts = {
        "found @1": sum(r["found_depth"] == 1 for r in rows),
        "found @2-5": sum(r["found_depth"] is not None and 2 <= r["found_depth"] <= 5 for r in rows),
        "found @6-10": sum(r["found_depth"] is not None and r["found_depth"] >= 6 for r in rows),
        "mode exhaustion": sum(r["failure"] == "mode_exhaustion" for r in rows),
        "step budget": sum(r["failure"] == "step_budget" for r in rows),
    }
    shown = {k: v for k, v in parts.items() if v}
    fig, ax = plt.subplots(figsize=(8, 5))
    # Flows are shares of the episodes, so a branch's width is its share (scale 1).
    sankey = Sankey(ax=ax, unit=None, scale=1.0, gap=0.5, shoulder=0.03)
    flows = [1.0] + [-v / n for v in shown.values()]
    labels = [f"{n} episodes"] + [
        f"{k if k.startswith('found') else k.replace(' ', chr(10))}\n{v} ({100 * v / n:.0f}%)" for k, v in shown.items()
    ]
    orientations = [0] + [1 if k.startswith("found") else -1 for k in shown]
    sankey.add(flows=flows, labels=labels, orientations=orientations, facecolor="#8fbcd4")
    sankey.finish()
    ax.set_aspect("equal", adjustable="box")  # Sankey's datalim + fixed limits makes matplotlib warn
    ax.set_title(title)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
