"""Markdown tables of results: one writer, the cells of the two protocols' tables, and the ablation
study's tables with the paper's claims checked on them (`python -m eval.ablations`, the README)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from flowmaps.ablations import RECIPE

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


def with_interval(value: float, bounds=None, scale: float = 1.0, digits: int = 3, signed: bool = False) -> str:
    """`value` (times `scale`) to `digits` decimals, followed by its interval `[low, high]` when `bounds` is given."""
    sign = "+" if signed else ""
    text = f"{scale * value:{sign}.{digits}f}"
    return (
        text
        if bounds is None
        else f"{text} [{scale * bounds[0]:{sign}.{digits}f}, {scale * bounds[1]:{sign}.{digits}f}]"
    )


def distributional_cells(values: dict, bounds: dict | None = None) -> list[str]:
    """minFDE ... JS to three decimals, each with its interval where `bounds` holds one; blank where a method has
    no value (point predictors' shape metrics)."""
    return [with_interval(values[c], (bounds or {}).get(c)) if c in values else "" for c in DISTRIBUTIONAL_COLUMNS]


def belief_cells(values: dict, bounds: dict | None = None) -> list[str]:
    return [with_interval(values[c], (bounds or {}).get(c)) if c in values else "" for c in BELIEF_COLUMNS]


def objnav_cells(summary: dict, bounds: dict | None = None) -> list[str]:
    """SR and SPL in %, path length in metres and steps, to one decimal; each with its interval where `bounds`
    (column -> [low, high], as fractions for the rates) holds one."""
    return [
        with_interval(summary[c], (bounds or {}).get(c), 100 if c.startswith(_OBJNAV_RATES) else 1, 1)
        for c in OBJNAV_COLUMNS
    ]


# ----------------------------------------------------------------------------------------------
# The ablation study: result (eval.ablations.compare) row -> entry, the base row RECIPE

HARM_SE = 2.0  # a difference counts as harm when it is worse than the base by more than 2 standard errors


def claims(result: dict) -> list[str]:
    """The paper's reading of its ablations, one claim at a time, checked on these rows (mean over the
    habits, paired standard errors): confirmed or not, with the numbers."""
    base = result[RECIPE]
    rows = {row: e for row, e in result.items() if row != RECIPE}

    def worse(e: dict, name: str) -> bool:  # minFDE up or SR@1 down by more than HARM_SE standard errors
        d = e["minus_base"][name]
        sign = 1.0 if name == "minFDE" else -1.0
        return sign * d["mean"] > HARM_SE * d["standard_error"]

    def rise(e: dict) -> float:
        return e["minus_base"]["minFDE"]["mean"] / base["distributional"]["minFDE"]

    def drop(e: dict) -> float:
        return -e["minus_base"]["SR@1"]["mean"] / max(base["objnav"]["SR@1"], 1e-9)

    def numbers(e: dict) -> str:
        m, s = e["minus_base"]["minFDE"], e["minus_base"]["SR@1"]
        return (
            f"minFDE {m['mean']:+.3f} ± {m['standard_error']:.3f} m ({100 * rise(e):+.0f} %), "
            f"SR@1 {100 * s['mean']:+.1f} ± {100 * s['standard_error']:.1f} pts"
        )

    def per_habit_worse(e: dict) -> bool:
        return all(
            h["minus_base"]["minFDE"]["mean"] > 0 and h["minus_base"]["SR@1"]["mean"] <= 0
            for h in e["per_habit"].values()
        )

    def verdict(ok: bool) -> str:
        return "confirmed" if ok else "not confirmed"

    lines = []
    query, scene, types = (rows.get(f"{RECIPE}+{a}") for a in ("no_query_class", "no_scene_class", "no_type_emb"))
    minor = [rows[f"{RECIPE}+{a}"] for a in ("no_scene_encoder", "linear_bbox_emb") if f"{RECIPE}+{a}" in rows]
    if query is not None:
        others = [e for e in rows.values() if e is not query]
        most = all(rise(query) > rise(e) and drop(query) > drop(e) for e in others)
        lines.append(
            f"- Removing the query class hurts most, especially ObjNav (the largest harm on both protocols, "
            f"SR@1 falling by a larger share than minFDE rises): {verdict(most and drop(query) > rise(query))} "
            f"({numbers(query)}; the largest harm on both: {'yes' if most else 'no'}; SR@1 falls by "
            f"{100 * drop(query):.0f} % of the base against a {100 * rise(query):.0f} % rise of minFDE)."
        )
    if scene is not None:
        lines.append(
            f"- Removing the scene classes hurts substantially: "
            f"{verdict(worse(scene, 'minFDE') and worse(scene, 'SR@1'))} ({numbers(scene)})."
        )
    if types is not None and scene is not None:
        mild = (
            types["minus_base"]["minFDE"]["mean"] > 0
            and types["minus_base"]["SR@1"]["mean"] <= 0
            and rise(types) < rise(scene)
            and drop(types) < drop(scene)
        )
        lines.append(
            f"- Removing the type embedding hurts mildly (less than the scene classes): {verdict(mild)} "
            f"({numbers(types)})."
        )
    for e in minor:
        bound = types if types is not None else scene
        less = bound is None or (rise(e) <= rise(bound) and drop(e) <= drop(bound))
        lines.append(
            f"- {e['label'].capitalize()} hurts less but consistently (worse on every habit, less than "
            f"the type embedding): {verdict(less and per_habit_worse(e))} ({numbers(e)}; worse on every "
            f"habit: {'yes' if per_habit_worse(e) else 'no'})."
        )
    return lines


def delta(entry: dict, name: str, scale: float = 1.0, digits: int = 3) -> str:
    d = entry.get("minus_base", {}).get(name)
    return "" if d is None else f"{scale * d['mean']:+.{digits}f} ± {scale * d['standard_error']:.{digits}f}"


def summary_tables(result: dict, heading: str = "###") -> str:
    """The two tables in the paper's layout (averaged over the habits), with the paired differences,
    and the paper's claims checked against them."""
    habits = ", ".join(sorted({h for entry in result.values() for h in entry["per_habit"]}))
    dist = markdown_table(
        ["ablation", *DISTRIBUTIONAL_COLUMNS, "minFDE - base (SE)"],
        ([e["label"], *distributional_cells(e["distributional"]), delta(e, "minFDE")] for e in result.values()),
    )
    nav = markdown_table(
        ["ablation", *OBJNAV_COLUMNS, "SR@1 - base (SE, pts)", "SR@10 - base (SE, pts)"],
        (
            [e["label"], *objnav_cells(e["objnav"]), delta(e, "SR@1", 100, 1), delta(e, "SR@10", 100, 1)]
            for e in result.values()
        ),
    )
    return (
        f"{heading} Ablations, distributional (mean over habits {habits})\n\n{dist}\n\n"
        f"{heading} Ablations, ObjNav (mean over habits {habits})\n\n{nav}\n\n" + "\n".join(claims(result)) + "\n"
    )


def habit_tables(result: dict) -> str:
    """One table per habit (the headline columns), with the paired differences of that habit."""
    parts = []
    for habit in sorted({h for entry in result.values() for h in entry["per_habit"]}):
        rows = []
        for e in result.values():
            own = e["per_habit"][habit]
            d, n = own["distributional"], own["objnav"]
            rows.append(
                [
                    e["label"],
                    f"{d['minFDE']:.3f}",
                    f"{d['TV']:.3f}",
                    f"{d['JS']:.3f}",
                    *(f"{100 * n[c]:.1f}" for c in ("SR@1", "SR@10", "mSR", "mSPL")),
                    delta(own, "minFDE"),
                    delta(own, "SR@1", 100, 1),
                ]
            )
        table = markdown_table(
            [
                "ablation",
                "minFDE",
                "TV",
                "JS",
                "SR@1",
                "SR@10",
                "mSR",
                "mSPL",
                "minFDE - base (SE)",
                "SR@1 - base (SE, pts)",
            ],
            rows,
        )
        parts.append(f"Habit {habit}:\n\n{table}\n")
    return "\n".join(parts)


def seed_noise_table(noise: dict) -> str:
    """The base retrained with another seed beside the ablations, each paired against the base of one
    habit (`benchmarks/ablation_seed_noise.py`'s result): how far retraining alone moves a row."""
    rows = [[f"full model, seed {noise['seed']} (retrained)", *_differences(noise["seed_minus_base"])]]
    rows += [[label, *_differences(d)] for label, d in noise["ablation_minus_base"].items()]
    table = markdown_table(
        ["habit " + str(noise["habit"]), "minFDE - base (SE)", "SR@1 - base (SE, pts)", "SR@10 - base (SE, pts)"], rows
    )
    return f"{table}\n"


def _differences(d: dict) -> list[str]:
    return [
        delta({"minus_base": d}, "minFDE"),
        delta({"minus_base": d}, "SR@1", 100, 1),
        delta({"minus_base": d}, "SR@10", 100, 1),
    ]


def objnav_table(summaries: dict[str, dict], title: str, bounds: dict[str, dict | None] | None = None) -> str:
    """One row a run; `bounds`: per run, its intervals (`eval.core.bootstrap.interval_record`'s bounds)."""
    bounds = bounds or {}
    rows = ([name, str(s["episodes"]), *objnav_cells(s, bounds.get(name))] for name, s in summaries.items())
    shown = any(bounds.values())
    return (
        f"### {title}\n\n"
        + markdown_table(["method", "episodes", *OBJNAV_COLUMNS], rows)
        + "\n\nSR and SPL in %, path in metres, steps = 0.2 s control ticks"
        + ("; [95 % interval, bootstrap over homes]" if shown else "")
        + ".\n"
    )
