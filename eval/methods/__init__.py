"""Every method by name, from one registry (`eval.methods.registry`): each method module registers its
methods beside their code when it is imported here, and every list (the commands' choices and `--help`,
the tables, the Makefile targets, the benchmarks) derives from the registry's tags.

Methods answer a `eval.core.protocol.Query`; `build_method` makes one for a habit from the data set root
(FreqPrior's table), the checkpoint roots (the trained models: FlowMaps, HOMER, SGM) and the method
options, namespaced by family (`{"flowmaps": {"config": "cpu", "solver": "euler", "nfe": 20}, "llm":
LLMSettings(...)}`). A name of the
form `package.module:factory`, or an installed plug-in's name, builds a user's method the same way.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

# The shipped methods, in the order the tables list them; importing a module registers its methods.
# isort: off
from eval.methods import flowmaps_method, homer, sgm, priors, baselines, llm, lgx  # noqa: F401

# isort: on
from eval.core.provenance import REPOSITORY
from eval.methods.base import ExploringMethod, Method, OnlineMethod
from eval.methods.registry import BuildContext, build, method_names
from flowmaps.flow import DEFAULT_NFE, DEFAULT_SOLVER

# Where training writes (FlowMaps runs/habit<h>/<config>/, HOMER and SGM runs/habit<h>/<model>/) and so where
# evaluation looks first; then the shipped checkpoints/ (the repository's, from any other folder). What you
# trained is what you evaluate.
TRAINING_ROOT = Path("runs")
SHIPPED_ROOT = Path("checkpoints") if Path("checkpoints").is_dir() else REPOSITORY / "checkpoints"
# The suite's reference method: the commands' default; and the prior the scripted Gymnasium agent follows.
REFERENCE_METHOD, PRIOR_METHOD = "flowmaps", "freqprior"
CHECKPOINT_ROOTS = (TRAINING_ROOT, SHIPPED_ROOT)


def build_method(
    name: str,
    habit: int,
    data: Path,
    checkpoints: Sequence[Path] | Path = CHECKPOINT_ROOTS,
    options: Mapping[str, object] | None = None,
    protocol: str | None = None,
) -> Method | OnlineMethod | ExploringMethod:
    """A method by name, registered or a plug-in (`eval.methods.registry.build`); trained ones load their
    checkpoint of the habit from the first root in `checkpoints` that holds one; `protocol`: check that
    it answers what that protocol asks."""
    roots = (checkpoints,) if isinstance(checkpoints, (str, Path)) else tuple(checkpoints)
    context = BuildContext(habit, Path(data), tuple(Path(root) for root in roots), dict(options or {}))
    return build(name, context, protocol)


def method_options(
    flowmaps_config: str = "cpu",
    llm_settings=None,
    flowmaps_solver: str = DEFAULT_SOLVER,
    flowmaps_nfe: int = DEFAULT_NFE,
) -> dict[str, object]:
    """The namespaced options of the shipped method families: FlowMaps' configuration and the ODE solver its
    samples are integrated by, with its velocity evaluations (`eval.cli.FlowMapsOptions`); the LLM settings."""
    flowmaps = {"config": flowmaps_config, "solver": flowmaps_solver, "nfe": flowmaps_nfe}
    return {"flowmaps": flowmaps, **({"llm": llm_settings} if llm_settings is not None else {})}


__all__ = [
    "CHECKPOINT_ROOTS",
    "PRIOR_METHOD",
    "REFERENCE_METHOD",
    "TRAINING_ROOT",
    "BuildContext",
    "ExploringMethod",
    "Method",
    "OnlineMethod",
    "build_method",
    "method_names",
    "method_options",
]
