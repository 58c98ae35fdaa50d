"""The results tables of README.md and docs/results.md, rendered from benchmarks/results/*.json (no numbers
typed by hand); `python benchmarks/tables.py` runs `main`.

    python benchmarks/tables.py                 # print every table
    python benchmarks/tables.py --readme        # write them into the generated blocks of README.md and docs/results.md
    python benchmarks/tables.py --readme --check   # exit 1 if a block differs from the result files

README.md holds the headline tables (habit<h>), docs/results.md the others. Each file marks each table it
shows as a generated block, `<!-- begin generated: NAME ... -->` to
`<!-- end generated: NAME -->`; the text between is this script's rendering of NAME and nothing else:
habit<h> (the paper-protocol tables of habit h), belief-<planner>-habit<h> (the belief search beside
the paper protocol), planners-habit<h> (lookahead against greedy), ablations (the study's summary
tables and the paper's claims), ablations-habits (one table per habit), ablations-seed-noise (the
base retrained with another seed beside the ablations), compute-test (what `make results` took on the test
split) and shipped-models (each habit's shipped FlowMaps checkpoint: its recipe, steps and validation losses).

Distributional numbers of habit h come from results/distributional_habit<h>.json (`eval.results.make`
adds each method's run to it), over those of results/distributional_all.json (`eval/distributional.py
--habit all`). FlowMaps trained under another configuration (`--flowmaps-config C`) adds a row flowmaps_C
from results/distributional_habit<h>_flowmaps_C.json and results/objnav_habit<h>_flowmaps_C.json. The file
names: `eval.results.result_files`.

Per habit: the distributional table, the ObjNav table of every method with a
results/objnav_habit<h>_<method>.json, FlowMaps against the best non-oracle method on SR@1 and mSR
(its rank, and where both files hold their episodes' homes the paired difference with its 95 % interval
over homes and the verdict of `python -m eval.compare`: better, worse or not distinguishable at 95 %),
and FlowMaps' share of the FreqPrior -> OraclePosterior gap on minFDE@50. A cell shows its mean's 95 %
interval, `mean [low, high]`, where the result file records one (`intervals`, eval.core.bootstrap), and
the mean alone where the file holds means only.

Splits: a habit's headline block (habit<h>) shows the test split's result files (`..._test.json`) once
any of its tables has one, each table's header naming the split and its homes ("habit 2, test split, 100
homes"); the minival tables then go to docs/results.md as the development split, block dev-habit<h>, in a
section this script writes there when a block is missing from it. A belief-search block
(belief-<planner>-habit<h>) does the same with the test split's belief-search files, its minival table
going into dev-habit<h> too. Until the test split is measured the blocks show minival, unlabelled.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import Counter
from pathlib import Path

from sim.dataset import HABIT_IDS

from eval.core import comparison
from eval.core.provenance import REPOSITORY
from eval.core.records import DEFAULT_SPLIT
from eval.core.tables import (
    BELIEF_COLUMNS,
    DISTRIBUTIONAL_COLUMNS,
    OBJNAV_COLUMNS,
    belief_cells,
    distributional_cells,
    habit_tables,
    markdown_table,
    objnav_cells,
    seed_noise_table,
    summary_tables,
    with_interval,
)
from eval.methods.registry import method_names
from eval.results import result_files
from eval.results.result_files import RESULTS, SPLIT_HOMES, table_methods
from eval.results.runs import plan
from flowmaps.checkpoints import read_checkpoint_summary
from flowmaps.configs import recipe_of

README = REPOSITORY / "README.md"
# The other files with generated blocks, relative to the README's folder: written and checked with it
# (required beside the project's README.md, taken where present beside any other).
PAGES = ("docs/results.md", "benchmarks/README.md")
# The split the headline tables show once its result files exist, and the page the minival tables then go to.
HEADLINE_SPLIT = "test"
DEVELOPMENT_PAGE = "docs/results.md"
# The tables' rows, from the method registry's tags in its order (the oracles last); installed plug-ins
# after the shipped methods. Rows that need an LLM server are listed with that note until their result
# files exist.
ORACLES = frozenset(method_names(tag="oracle"))
_LLM = frozenset(method_names(tag="llm"))
_PLUGINS = tuple(n for n in method_names() if n not in method_names(plugins=False))
NAV_ORDER = tuple(n for n in method_names(tag="objnav") if n not in _LLM) + _PLUGINS
LLM_DISTRIBUTIONAL = tuple(n for n in method_names(tag="distributional") if n in _LLM)
LLM_NAV = tuple(n for n in method_names(tag="objnav") if n in _LLM)
NEEDS_LLM = "needs an LLM server"


def distributional(results: Path, habit: int, split: str = DEFAULT_SPLIT) -> dict[str, dict]:
    """A habit's distributional rows on `split`: the `--habit all` run's, each replaced by the habit's own file's."""
    rows = {}
    for path in (result_files.distributional_all(results, split), result_files.distributional(results, habit, split)):
        if path.is_file():
            held = json.loads(path.read_text())
            objects = held.get("per_object", {})  # the habit's own file: each method's objects, for pairing
            rows.update(
                (name, values["per_habit"][str(habit)] | ({"per_object": objects[name]} if name in objects else {}))
                for name, values in held["methods"].items()
                if str(habit) in values.get("per_habit", {})
            )
    if not rows:
        return {}
    for variant, path in result_files.flowmaps_variants(results, "distributional", habit, split):
        rows[variant] = json.loads(path.read_text())["methods"]["flowmaps"]["per_habit"][str(habit)]
    return dict(sorted(rows.items(), key=lambda item: not item[0].startswith("flowmaps")))


def objnav_records(results: Path, habit: int, split: str = DEFAULT_SPLIT) -> dict[str, dict]:
    """The ObjNav result files of a habit on `split` (summary.json of eval/objnav.py), by row name."""
    records = {}
    for name in NAV_ORDER + LLM_NAV:
        path = result_files.objnav(results, habit, name, split)
        if path.is_file():
            records[name] = json.loads(path.read_text())
        if name == "flowmaps":
            for variant, variant_path in result_files.flowmaps_variants(results, "objnav", habit, split):
                records[variant] = json.loads(variant_path.read_text())
    return records


# Result files that record no library versions predate that record; they were measured on this release.
UNRECORDED_MUJOCO = "4.0.0"


def mujoco_release(record: dict) -> str:
    """The MuJoCo release a result file was measured on (its provenance or stamp records it)."""
    machine = (record.get("provenance") or {}).get("machine") or (record.get("stamp") or {}).get("machine") or {}
    return machine.get("mujoco") or UNRECORDED_MUJOCO


def release_label(records: dict[str, dict]) -> tuple[str, str]:
    """The MuJoCo release of a table of episodes: (for its first header cell, for a line under it). One
    release goes into the header ("MuJoCo 4.2.0"); several are named with their rows under the table."""
    by_release: dict[str, list[str]] = {}
    for name, record in records.items():
        by_release.setdefault(mujoco_release(record), []).append(name)
    if len(by_release) == 1:
        return f", MuJoCo {next(iter(by_release))}", ""
    return "", "Physics: " + "; ".join(f"MuJoCo {r} ({', '.join(names)})" for r, names in sorted(by_release.items()))


def split_label(split: str, records) -> str:
    """What a table's first header cell says of its homes: ", <split> split, <N> homes", N from the result
    files' intervals (several counts: each, "2/100"), else the split's size."""
    counts = sorted({(record.get("intervals") or {}).get("homes") for record in records} - {None})
    return f", {split} split, {'/'.join(map(str, counts or [SPLIT_HOMES[split]]))} homes"


def bounds_of(record: dict) -> dict | None:
    """A result's bootstrap intervals over homes (column -> [low, high]); None where the file holds none."""
    return (record.get("intervals") or {}).get("bounds")


def _waiting(names, rows: dict, columns) -> list[list[str]]:
    return [[name, NEEDS_LLM, *[""] * (len(columns) - 1)] for name in names if name not in rows]


def dist_table(rows: dict[str, dict], habit: int, label: str = "") -> str:
    return markdown_table(
        [f"habit {habit}{label}", *DISTRIBUTIONAL_COLUMNS],
        [[name, *distributional_cells(values, bounds_of(values))] for name, values in rows.items()]
        + _waiting(LLM_DISTRIBUTIONAL, rows, DISTRIBUTIONAL_COLUMNS),
    )


def belief_dist_table(rows: dict[str, dict], habit: int, label: str = "") -> str:
    """minFDE with fewer samples and the belief on the true receptacle at tau_f, for the methods measured so."""
    measured = {name: values for name, values in rows.items() if any(c in values for c in BELIEF_COLUMNS)}
    if not measured:
        return ""
    return markdown_table(
        [f"habit {habit}{label}", *BELIEF_COLUMNS],
        [[name, *belief_cells(v, bounds_of(v))] for name, v in measured.items()],
    )


def nav_table(records: dict[str, dict], habit: int, label: str = "") -> str:
    """The ObjNav table of the result files `records`, with the MuJoCo release that measured them."""
    rows = {name: record["summary"] for name, record in records.items()}
    release, note = release_label(records)
    header = [f"habit {habit}{label}{release}", *(c.replace("path_length_m", "path (m)") for c in OBJNAV_COLUMNS)]
    table = markdown_table(
        header,
        [[name, *objnav_cells(rows[name], bounds_of(record))] for name, record in records.items()]
        + _waiting(LLM_NAV, rows, OBJNAV_COLUMNS),
    )
    return table + (f"\n\n{note}" if note else "")


BELIEF_METHODS = method_names(tag="belief") + _PLUGINS
PLANNERS = ("lookahead", "greedy")


def belief_search(results: Path, habit: int, planner: str, split: str = DEFAULT_SPLIT) -> dict[str, dict]:
    """results/objnav_belief_<planner>_habit<h>_<method>[_<split>].json (benchmarks/belief_search.py,
    eval.results.make): method -> summary.json."""
    rows = {}
    for name in BELIEF_METHODS:
        path = result_files.belief(results, planner, habit, name, split)
        if path.is_file():
            rows[name] = json.loads(path.read_text())
    return rows


def belief_table(
    nav_records: dict[str, dict], belief: dict[str, dict], habit: int, planner: str, label: str = ""
) -> str:
    """Every method under the belief search beside its paper-protocol row, with the ticks to find."""
    nav = {name: record["summary"] for name, record in nav_records.items()}
    shown = {f"{name} (paper)": nav_records[name] for name in belief if name in nav_records}
    release, note = release_label({**shown, **{f"{name} (belief)": record for name, record in belief.items()}})
    if note:  # the two searches measured apart: name each search's release
        paper, searched = (
            {mujoco_release(record) for record in records} for records in (shown.values(), belief.values())
        )
        if len(paper) == len(searched) == 1:
            note = f"Physics: the paper rows on MuJoCo {paper.pop()}, the belief-search rows on {searched.pop()}."
    header = [
        f"habit {habit}{label}{release}",
        "search",
        *(c.replace("path_length_m", "path (m)") for c in OBJNAV_COLUMNS),
        "ticks to find (found)",
        "mode exh.",
    ]
    rows = []
    for name, result in belief.items():
        if name in nav:
            rows.append([name, "paper", *objnav_cells(nav[name], bounds_of(nav_records[name])), "", ""])
        ticks = result.get("ticks_to_find", {}).get("found_mean")
        rows.append(
            [
                name if name not in nav else "",
                f"belief ({planner})",
                *objnav_cells(result["summary"], bounds_of(result)),
                "" if ticks is None else f"{ticks:.0f}",
                str(result["failures"]["mode_exhaustion"]),
            ]
        )
    return markdown_table(header, rows) + (f"\n\n{note}" if note else "")


def paired_verdict(name: str, record: dict, best: str, other: dict, column: str) -> str:
    """ ", difference to <best> <d> [<low>, <high>] pts over <H> homes: <verdict>": `record` against `other` on `column`
    paired episode by episode, the interval a bootstrap over homes and the verdict eval.compare's
    (eval.core.comparison); "" where a file holds no per-home record of its episodes (files written before
    they held the homes). Records that do not pair (other splits, homes or episodes) raise a CompareError."""
    if not all("home_seed" in (r.get("per_episode") or {}) for r in (record, other)):
        return ""
    return _difference([comparison.record_run(other, best), comparison.record_run(record, name)], column, 100, 1, "pts")


def _difference(runs: list, column: str, scale: float, digits: int, unit: str) -> str:
    """ ", difference to <A> <d> [<low>, <high>] <unit> over <H> homes: <verdict>" of runs[1] - runs[0] (A);
    "" under two homes (a quick look), where a bootstrap over homes says nothing."""
    if len(set(runs[0].homes.values())) < 2:
        return ""
    result = comparison.compare(runs)
    d, bounds = result.differences[0][column], result.difference_bounds[0][column]
    return (
        f", difference to {runs[0].label} {with_interval(d, bounds, scale, digits, signed=True)} {unit} over "
        f"{result.homes} homes: {comparison.verdict(column, bounds)}"
    )


def object_verdict(name: str, row: dict, other_name: str, other: dict, column: str, habit: int, split: str) -> str:
    """`paired_verdict` of two distributional rows, object by object, where both hold their objects
    (`per_object`: the files `eval.results.make` writes); "" where one does not."""
    if not all(column in r.get("per_object", {}) for r in (row, other)):
        return ""
    runs = [
        comparison.object_run(r["per_object"], habit, split, label) for label, r in ((other_name, other), (name, row))
    ]
    return _difference(runs, column, 1, 3, "m" if column.startswith("minFDE") else "nats")


def standing(records: dict[str, dict], name: str, column: str, prefix: str = "") -> str:
    """The row `name` against the best non-oracle, non-FlowMaps row on `column`: its rank by mean among the
    non-oracle rows, then `paired_verdict` against that best row; "" without other rows."""
    summary = {k: v["summary"] for k, v in records.items()}
    others = {k: v for k, v in summary.items() if k not in ORACLES and not k.startswith("flowmaps")}
    if not others:
        return ""
    best = max(others, key=lambda k: others[k][column])
    rank = 1 + sum(v[column] > summary[name][column] for v in others.values())
    return (
        f"- {prefix}{column}: {name} {100 * summary[name][column]:.1f} vs best non-oracle {best} "
        f"{100 * others[best][column]:.1f} -> ranks {rank} of {len(others) + 1} non-oracle methods"
        + paired_verdict(name, records[name], best, records[best], column)
    )


def belief_verdict(belief: dict[str, dict]) -> list[str]:
    """FlowMaps under the belief search against the best non-oracle method, and its share of the
    FreqPrior -> oracle gap on mSR and mSPL."""
    if "flowmaps" not in belief:
        return []
    lines = [standing(belief, "flowmaps", column, "belief search, ") for column in ("SR@1", "mSR", "mSPL")]
    summary = {k: v["summary"] for k, v in belief.items()}
    if {"freqprior", "oracle_posterior"} <= set(summary):
        for column in ("mSR", "mSPL"):
            f, p, o = (summary[k][column] for k in ("flowmaps", "freqprior", "oracle_posterior"))
            if o != p:
                lines.append(
                    f"- belief search, {column}: FlowMaps closes {100 * (f - p) / (o - p):.0f} % of the "
                    f"FreqPrior -> OraclePosterior gap"
                )
    return [line for line in lines if line]


def planner_table(results: Path, habit: int) -> str:
    """Lookahead against greedy on the methods measured under both on minival: SR@1, mSR and mSPL."""
    both = {planner: belief_search(results, habit, planner) for planner in PLANNERS}
    names = [name for name in BELIEF_METHODS if all(name in both[p] for p in PLANNERS)]
    if not names:
        return ""
    release, note = release_label({f"{name} {p}": both[p][name] for name in names for p in PLANNERS})
    header = [f"habit {habit}{release}", *(f"{c} {p}" for c in ("SR@1", "mSR", "mSPL") for p in PLANNERS)]
    rows = [
        [name, *(f"{100 * both[p][name]['summary'][c]:.1f}" for c in ("SR@1", "mSR", "mSPL") for p in PLANNERS)]
        for name in names
    ]
    return markdown_table(header, rows) + (f"\n\n{note}" if note else "")


RECEPTACLE_MODELS = table_methods("receptacle")  # each one's file holds it beside the untrained references


def receptacle_rows(results: Path, habit: int, split: str = DEFAULT_SPLIT) -> dict[str, dict]:
    """The receptacle-accuracy rows of a habit on `split`, from every trained ranker's file (the references once)."""
    merged: dict[str, dict] = {}
    for model in RECEPTACLE_MODELS:
        path = result_files.receptacle(results, habit, model, split)
        if path.is_file():
            for name, values in json.loads(path.read_text())["methods"].items():
                merged.setdefault(name, values)
    return merged


def receptacle_table(merged: dict[str, dict], habit: int, label: str = "") -> str:
    """Top-1 / top-5 receptacle at tau_f on the protocol's queries (the learned baselines' accuracy commands),
    and the log-loss and Brier score of each method's belief where the files hold them."""
    if not merged:
        return ""
    scored = any("LogLoss" in v for v in merged.values())  # the belief's scores, in files written since they exist

    def cells(v: dict) -> list[str]:
        bounds = bounds_of(v) or {}
        rates = [with_interval(v[c], bounds.get(c), 100, 1) for c in ("top1", "top5")]
        return rates + [with_interval(v[c], bounds.get(c)) if c in v else "" for c in ("LogLoss", "Brier")] * scored

    return markdown_table(
        [f"habit {habit}{label}", "top-1 receptacle", "top-5 receptacle", *(["log-loss", "Brier"] * scored)],
        ([name, *cells(v)] for name, v in merged.items()),
    )


def verdict(records: dict[str, dict], dist: dict[str, dict], habit: int, split: str = DEFAULT_SPLIT) -> list[str]:
    """Each FlowMaps row of the ObjNav table against the best non-oracle method on SR@1 and mSR (`standing`),
    and its share of the FreqPrior -> OraclePosterior gap on minFDE@50 with its paired difference to
    FreqPrior (`object_verdict`)."""
    lines = []
    flowmaps = [k for k in {**records, **dist} if k.startswith("flowmaps")]
    for fm_name in (k for k in flowmaps if k in records):
        lines += [standing(records, fm_name, column) for column in ("SR@1", "mSR")]
    for fm_name in (k for k in flowmaps if k in dist):
        if {"freqprior", "oracle_posterior"} <= set(dist):
            f, p, o = (dist[k]["minFDE"] for k in (fm_name, "freqprior", "oracle_posterior"))
            share = (p - f) / (p - o) if p != o else float("nan")
            lines.append(
                f"- minFDE@50: freqprior {p:.3f}, {fm_name} {f:.3f}, oracle {o:.3f} m -> FlowMaps closes "
                f"{100 * share:.0f} % of the FreqPrior -> OraclePosterior gap"
                + object_verdict(fm_name, dist[fm_name], "freqprior", dist["freqprior"], "minFDE", habit, split)
            )
    return [line for line in lines if line]


def measured(results: Path, habit: int, split: str) -> bool:
    """Whether a headline table of the habit has a result file of `split`."""
    return any(
        (
            distributional(results, habit, split),
            objnav_records(results, habit, split),
            receptacle_rows(results, habit, split),
        )
    )


def habit_block(results: Path, habit: int, split: str = DEFAULT_SPLIT, labelled: bool = False) -> str:
    """A habit's paper-protocol results on `split`: the distributional and ObjNav tables, receptacle
    accuracy, and FlowMaps against the best non-oracle method; `labelled`: each header names the split."""
    dist, records = distributional(results, habit, split), objnav_records(results, habit, split)
    receptacles = receptacle_rows(results, habit, split)
    nav = {name: record["summary"] for name, record in records.items()}

    def label(rows) -> str:
        return split_label(split, rows) if labelled else ""

    parts = [
        dist_table(dist, habit, label(dist.values())) if dist else "",
        belief_dist_table(dist, habit, label(dist.values())),
        nav_table(records, habit, label(records.values())) if nav else "",
        receptacle_table(receptacles, habit, label(receptacles.values())),
        "\n".join(verdict(records, dist, habit, split)),
    ]
    return "\n\n".join(part for part in parts if part)


def belief_block(results: Path, habit: int, planner: str, split: str = DEFAULT_SPLIT, labelled: bool = False) -> str:
    """Every method under the belief search with `planner` on `split`, beside its paper-protocol row, and
    FlowMaps' standing; "" where nothing is measured so."""
    belief = belief_search(results, habit, planner, split)
    if not belief:
        return ""
    label = split_label(split, belief.values()) if labelled else ""
    table = belief_table(objnav_records(results, habit, split), belief, habit, planner, label)
    return table + "\n\n" + "\n".join(belief_verdict(belief))


def compute_table(results: Path, split: str = HEADLINE_SPLIT) -> str:
    """What measuring `split`'s tables took (`make results`, its record make_results_<split>.json): per table
    the runs finished of those planned and their wall and CPU hours, then the machine and the workers."""
    path = results / f"make_results_{split}.json"
    if not path.is_file():
        return ""
    held = json.loads(path.read_text())
    finished = [entry for entry in held["runs"].values() if entry["finished"]]
    planned = Counter(run.table for run in plan(result_files.TABLES, HABIT_IDS, split=split))
    rows = []
    for table in result_files.TABLES:
        mine = [entry for entry in finished if entry["table"] == table]
        wall, cpu = (sum(entry[key] for entry in mine) / 3600 for key in ("wall_s", "cpu_s"))
        rows.append([table, f"{len(mine)} of {planned[table]}", f"{wall:.2f}", f"{cpu:.2f}"])
    wall, cpu = (sum(entry[key] for entry in finished) / 3600 for key in ("wall_s", "cpu_s"))
    rows.append(["all", f"{len(finished)} of {sum(planned.values())}", f"{wall:.2f}", f"{cpu:.2f}"])
    machines = sorted({f"{entry['cpu']}, {entry['cores']} cores" for entry in finished})
    workers = Counter(entry["workers"] for entry in finished)
    shown = ", ".join(f"{count} runs on {n}" for n, count in sorted(workers.items()))
    header = [f"{split} split, `make results`", "runs finished", "wall (h)", "CPU (h)"]
    return (
        markdown_table(header, rows)
        + f"\n\nMachine: {'; '.join(machines) or 'none recorded'}; workers: {shown or 'none'} "
        + f"(`benchmarks/results/{path.name}`, each run's command and attempts)."
    )


def shipped_models_table(checkpoints: Path = REPOSITORY / "checkpoints", configuration: str = "cpu") -> str:
    """Each habit's shipped FlowMaps model of `configuration` (checkpoints/habit<h>/<configuration>): the recipe
    it holds (`flowmaps.configs.recipe_of`), its training steps and validation losses, and when it was
    exported, from its checkpoint.json."""
    rows = []
    for habit in HABIT_IDS:
        directory = checkpoints / f"habit{habit}" / configuration
        if not directory.is_dir():
            continue
        config, step, info = read_checkpoint_summary(directory)
        validation = info.get("validation", {})
        losses = [validation.get(part, {}).get("validation_loss") for part in ("network", "vae")]
        rows.append(
            [
                str(habit),
                f"`{recipe_of(config)}`",
                str(step),
                str(info.get("training_steps", {}).get("vae", "")),
                *("" if loss is None else f"{loss:.4f}" for loss in losses),
                info.get("exported", ""),
            ]
        )
    if not rows:
        return ""
    header = ["habit", "recipe", "flow steps", "VAE steps", "flow validation loss", "VAE validation loss", "exported"]
    return markdown_table(header, rows)


def blocks(results: Path = RESULTS) -> dict[str, str]:
    """Every table the README and its pages show, by the name of its generated block, from the result files
    in `results`: a habit's headline and belief-search blocks on the test split where it is measured (the
    minival ones then in dev-habit<h>), else on minival."""
    rendered = {}
    for habit in HABIT_IDS:
        headline = HEADLINE_SPLIT if measured(results, habit, HEADLINE_SPLIT) else DEFAULT_SPLIT
        rendered[f"habit{habit}"] = habit_block(results, habit, headline, labelled=headline != DEFAULT_SPLIT)
        development = [habit_block(results, habit, labelled=True)] if headline != DEFAULT_SPLIT else []
        rendered[f"planners-habit{habit}"] = planner_table(results, habit)
        for planner in PLANNERS:
            split = HEADLINE_SPLIT if belief_search(results, habit, planner, HEADLINE_SPLIT) else DEFAULT_SPLIT
            rendered[f"belief-{planner}-habit{habit}"] = belief_block(
                results, habit, planner, split, labelled=split != DEFAULT_SPLIT
            )
            if split != DEFAULT_SPLIT:
                development.append(belief_block(results, habit, planner, labelled=True))
        rendered[f"dev-habit{habit}"] = "\n\n".join(part for part in development if part)
    ablation_results = results / "ablations.json"  # python -m eval.ablations --results
    if ablation_results.is_file():
        result = json.loads(ablation_results.read_text())
        rendered["ablations"], rendered["ablations-habits"] = summary_tables(result, "####"), habit_tables(result)
    rendered[f"compute-{HEADLINE_SPLIT}"] = compute_table(results)
    rendered["shipped-models"] = shipped_models_table()
    noise = sorted(results.glob("ablation_seed_noise_habit*.json"))  # benchmarks/ablation_seed_noise.py
    if noise:
        rendered["ablations-seed-noise"] = "\n".join(seed_noise_table(json.loads(p.read_text())) for p in noise)
    return {name: text.strip() for name, text in rendered.items() if text.strip()}


BLOCK = re.compile(
    r"(?P<begin><!-- begin generated: (?P<name>[\w-]+)[^>]*-->\n)(?P<body>.*?)"
    r"(?P<end><!-- end generated: (?P=name) -->)",
    re.S,
)


def rewrite(text: str, rendered: dict[str, str]) -> tuple[str, list[str]]:
    """`text` with every generated block's body replaced by its rendering; and the names of the blocks
    there is nothing to render for (kept as they are)."""
    missing = []

    def body(match: re.Match) -> str:
        name = match["name"]
        if name not in rendered:
            missing.append(name)
            return match[0]
        return f"{match['begin']}\n{rendered[name]}\n\n{match['end']}"

    return BLOCK.sub(body, text), missing


def targets(readme: Path) -> list[Path]:
    """The README and the pages beside it whose generated blocks are written and checked with it."""
    pages = [readme.parent / page for page in PAGES]
    required = readme.resolve() == README.resolve()
    return [readme, *(page for page in pages if required or page.is_file())]


DEVELOPMENT_HEADING = "## The development split (minival)"
DEVELOPMENT_INTRO = (
    "The README's headline tables show the test split for the habits measured on it; these are the same\n"
    "tables on the 25 minival homes, the development split on which recipes and options are chosen\n"
    "([protocols.md](protocols.md#splits)). `python benchmarks/tables.py --readme` writes this section."
)


def development_section(rendered: dict[str, str]) -> str:
    """The development split's section of docs/results.md: every dev-habit<h> block, in habit order."""
    parts = [DEVELOPMENT_HEADING, DEVELOPMENT_INTRO]
    for habit in HABIT_IDS:
        name = f"dev-habit{habit}"
        if name in rendered:
            parts.append(f"Habit {habit}:")
            parts.append(
                f"<!-- begin generated: {name} (python benchmarks/tables.py --readme) -->\n\n"
                f"{rendered[name]}\n\n<!-- end generated: {name} -->"
            )
    return "\n\n".join(parts) + "\n"


def place_development(text: str, rendered: dict[str, str]) -> tuple[str, list[str]]:
    """`text` (docs/results.md) with its development section written whole (appended where it has none)
    when a dev-habit<h> block that has a rendering is missing from it; and the names of those blocks."""
    held = {match["name"] for match in BLOCK.finditer(text)}
    absent = [name for name in rendered if name.startswith("dev-habit") and name not in held]
    if not absent:
        return text, []
    start = text.find(f"\n{DEVELOPMENT_HEADING}\n")
    if start < 0:
        before, after = text.rstrip("\n") + "\n\n", ""
    else:
        end = text.find("\n## ", start + len(DEVELOPMENT_HEADING) + 2)
        before, after = text[: start + 1], "" if end < 0 else "\n" + text[end + 1 :]
    return before + development_section(rendered) + after, absent


def update(path: Path, rendered: dict[str, str], check: bool, development: bool = False) -> int:
    """Write (or with `check`, compare) one file's generated blocks: 0, 1 if a block is stale, missing or
    has nothing to render it from (check only), 2 if the file cannot be read. `development`: the page that
    holds the development split's blocks (`place_development`)."""
    try:
        text = path.read_text()
    except OSError as exc:
        print(f"error: cannot read {path}: {exc.strerror}", file=sys.stderr)
        return 2
    new, missing = rewrite(text, rendered)
    for name in missing:
        print(f"{path}: block {name} has no result files to render it from; left as it is", file=sys.stderr)
    new, absent = place_development(new, rendered) if development else (new, [])
    if check:
        stale = [
            m["name"] for m, n in zip(BLOCK.finditer(text), BLOCK.finditer(rewrite(text, rendered)[0])) if m[0] != n[0]
        ]
        for name in stale:
            print(
                f"{path}: block {name} differs from the result files (python benchmarks/tables.py --readme)",
                file=sys.stderr,
            )
        for name in absent:
            print(f"{path}: block {name} is missing (python benchmarks/tables.py --readme writes it)", file=sys.stderr)
        return 1 if stale or missing or absent else 0
    if new != text:
        path.write_text(new)
    print(f"{path}: {len(BLOCK.findall(new)) - len(missing)} generated blocks written")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/tables.py", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--readme",
        type=Path,
        nargs="?",
        const=README,
        metavar="PATH",
        help="write the tables into the generated blocks of the README (default README.md) "
        f"and of the pages beside it ({', '.join(PAGES)})",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="with --readme: change nothing, exit 1 if a block differs from its rendering",
    )
    parser.add_argument(
        "--results",
        type=Path,
        default=RESULTS,
        metavar="DIR",
        help="the folder of the result files (default benchmarks/results)",
    )
    args = parser.parse_args(argv)
    rendered = blocks(args.results)
    if args.readme is None:
        for name, text in rendered.items():
            print(f"<!-- {name} -->\n\n{text}\n")
        return 0
    development = args.readme.parent / DEVELOPMENT_PAGE
    return max(update(path, rendered, args.check, path == development) for path in targets(args.readme))
