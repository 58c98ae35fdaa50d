"""The tables' result files: their names in benchmarks/results/, what `eval.results.make` writes and
`eval.results.readme_tables` reads, and the methods each table has a file (or a row) of. A minival
result's name carries no split; another split's ends in `_<split>`, as the protocols' default outputs do
(`eval.core.run_folder.homes_label`): `objnav_habit2_flowmaps.json` (minival),
`objnav_habit2_flowmaps_test.json` (the test split)."""

from __future__ import annotations

from pathlib import Path

from sim.dataset import EVALUATION_SPLITS, MINIVAL_SIZE, TEST_SIZE

from eval.core.provenance import REPOSITORY
from eval.core.records import DEFAULT_SPLIT
from eval.core.run_folder import homes_label
from eval.methods.registry import method_names

RESULTS = REPOSITORY / "benchmarks" / "results"
BELIEF_PLANNER = "lookahead"  # the planner of the belief-search tables every method is measured under
TABLES = ("distributional", "objnav", "belief", "receptacle")
SPLIT_HOMES = {DEFAULT_SPLIT: MINIVAL_SIZE, "test": TEST_SIZE}  # the homes of a split's full run


def table_methods(table: str) -> tuple[str, ...]:
    """The methods a table measures with no LLM server, in the registry's order (the method registry's tag of
    the table): every one a run of its own, but receptacle accuracy's, where the trained rankers (homer,
    sgm) each have a run and the untrained references (freqprior, last_seen, oracle_posterior) are
    measured beside them."""
    names = [name for name in method_names(tag=table) if name not in method_names(tag="llm")]
    if table == "receptacle":
        names = [name for name in names if name in method_names(tag="trained")]
    return tuple(names)


def distributional(results: Path, habit: int, split: str = DEFAULT_SPLIT) -> Path:
    """One habit's distributional results, every method of the table (`eval.results.make` adds each as it runs)."""
    return results / f"distributional_habit{habit}{homes_label(split)}.json"


def distributional_all(results: Path, split: str = DEFAULT_SPLIT) -> Path:
    """`eval/distributional.py --habit all`'s summary.json: every habit at once."""
    return results / f"distributional_all{homes_label(split)}.json"


def objnav(results: Path, habit: int, method: str, split: str = DEFAULT_SPLIT) -> Path:
    """An ObjNav run under the paper's search: its summary.json."""
    return results / f"objnav_habit{habit}_{method}{homes_label(split)}.json"


def failures_figure(results: Path, habit: int, method: str, split: str = DEFAULT_SPLIT) -> Path:
    return results / f"objnav_habit{habit}_{method}{homes_label(split)}_failures.png"


def belief(results: Path, planner: str, habit: int, method: str, split: str = DEFAULT_SPLIT) -> Path:
    """An ObjNav run under the belief search with `planner`: its summary.json."""
    return results / f"objnav_belief_{planner}_habit{habit}_{method}{homes_label(split)}.json"


def receptacle(results: Path, habit: int, method: str, split: str = DEFAULT_SPLIT) -> Path:
    """`python -m eval.receptacle_accuracy`'s result: `method` beside the untrained references."""
    return results / f"receptacle_accuracy_habit{habit}_{method}{homes_label(split)}.json"


def flowmaps_variants(results: Path, kind: str, habit: int, split: str = DEFAULT_SPLIT) -> list[tuple[str, Path]]:
    """(flowmaps_<config>, result file) of FlowMaps under configurations other than the default, of `kind`
    (distributional, objnav) on `split`: `<kind>_habit<h>_flowmaps_<config>[_<split>].json`."""
    prefix, end = f"{kind}_habit{habit}_", homes_label(split)
    others = [homes_label(other) for other in EVALUATION_SPLITS if other not in (split, DEFAULT_SPLIT)]
    found = []
    for path in sorted(results.glob(f"{prefix}flowmaps_*{end}.json")):
        name = path.stem[len(prefix) : len(path.stem) - len(end)]
        if not any(name.endswith(other) for other in others):  # a minival name holds no split; skip the others'
            found.append((name, path))
    return found
