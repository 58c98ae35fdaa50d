"""Every method by name: one registry, and the subsets that each protocol runs.

Methods answer a `eval.core.protocol.Query`; `build_method` makes one for a habit from the data set root
(FreqPrior's table), the checkpoint roots (the trained models: FlowMaps, HOMER, SGM) and, for the
methods that ask an LLM, the LLM settings (server, model, cache).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from eval.methods.base import ExploringMethod, Method, OnlineMethod

DISTRIBUTIONAL_METHODS = ("flowmaps", "freqprior", "empirical_mean", "mean_flowmaps", "oracle_posterior")
LLM_METHODS = (
    "llm_prior",
    "naive_llm",
    "osg_llm",
    "ceg_llm",
    "tap_lgx",
)  # need an LLM server (or a cache with every reply)
EXPLORING_METHODS = ("tap_lgx",)  # drive the robot themselves: no belief over receptacles, no --search belief
DISTRIBUTIONAL_CHOICES = DISTRIBUTIONAL_METHODS + ("llm_prior",)  # the default run needs no server
# Where training writes (FlowMaps runs/habit<h>/<config>/, HOMER and SGM runs/habit<h>/<model>/) and so where
# evaluation looks first; then the shipped checkpoints/. What you trained is what you evaluate.
TRAINING_ROOT = Path("runs")
CHECKPOINT_ROOTS = (TRAINING_ROOT, Path("checkpoints"))
OBJNAV_METHODS = (
    "flowmaps",
    "homer",
    "sgm",
    "freqprior",
    "osg_sp",
    "ceg_sp",
    "last_seen",
    "oracle_posterior",
    "random",
    "naive_llm",
    "osg_llm",
    "ceg_llm",
    "tap_lgx",
)


def _flowmaps(habit, data, checkpoints, config):
    from eval.methods.flowmaps_method import FlowMaps, find_checkpoint

    return FlowMaps(find_checkpoint(checkpoints, habit, config))


def _mean_flowmaps(habit, data, checkpoints, config):
    from eval.methods.flowmaps_method import MeanFlowMaps

    return MeanFlowMaps(_flowmaps(habit, data, checkpoints, config))


def _freqprior(habit, data, checkpoints, config):
    from eval.methods.priors import FreqPrior

    return FreqPrior(data, habit, checkpoints)


def _homer(habit, data, checkpoints, config):
    from eval.methods.homer import Homer

    return Homer.for_habit(checkpoints, habit)


def _sgm(habit, data, checkpoints, config):
    from eval.methods.sgm import SGM, find_checkpoint

    return SGM.from_checkpoint(find_checkpoint(checkpoints, habit))


def _scored_search(kind: str):
    def build(habit, data, checkpoints, config):
        from eval.methods.baselines import ScoredSearch

        return ScoredSearch(_freqprior(habit, data, checkpoints, config), kind)

    return build


def _last_seen(habit, data, checkpoints, config):
    from eval.methods.baselines import LastSeen

    return LastSeen(_freqprior(habit, data, checkpoints, config))


def _oracle_posterior(habit, data, checkpoints, config):
    from eval.methods.priors import OraclePosterior

    return OraclePosterior()


def _empirical_mean(habit, data, checkpoints, config):
    from eval.methods.priors import EmpiricalMean

    return EmpiricalMean()


def _random(habit, data, checkpoints, config):
    from eval.methods.baselines import RandomOrder

    return RandomOrder()


BUILDERS: dict[str, Callable] = {
    "flowmaps": _flowmaps,
    "mean_flowmaps": _mean_flowmaps,
    "freqprior": _freqprior,
    "homer": _homer,
    "sgm": _sgm,
    "osg_sp": _scored_search("osg"),
    "ceg_sp": _scored_search("ceg"),
    "last_seen": _last_seen,
    "oracle_posterior": _oracle_posterior,
    "empirical_mean": _empirical_mean,
    "random": _random,
}


def _llm_method(name: str):
    def build(habit, data, checkpoints, llm):
        from eval.llm.client import LLMClient
        from eval.methods.baselines import ScoredSearch
        from eval.methods.llm import LLMProbabilities, LLMRanking, NaiveLLM

        client, prior = LLMClient(llm), _freqprior(habit, data, checkpoints, None)
        if name == "tap_lgx":
            from eval.methods.lgx import TapLGX

            return TapLGX(client, prior)
        if name in ("osg_llm", "ceg_llm"):
            return ScoredSearch(LLMProbabilities(client, prior), name[:3], "llm")
        return (NaiveLLM if name == "naive_llm" else LLMRanking)(client, prior)

    return build


LLM_BUILDERS: dict[str, Callable] = {name: _llm_method(name) for name in LLM_METHODS}


def build_method(
    name: str,
    habit: int,
    data: Path,
    checkpoints: Sequence[Path] | Path,
    flowmaps_config: str = "cpu",
    choices: Sequence[str] = tuple(BUILDERS) + LLM_METHODS,
    llm=None,
) -> Method | OnlineMethod | ExploringMethod:
    """A method by name (one of `choices`); trained ones load their checkpoint of the habit from the
    first root in `checkpoints` that holds one (FlowMaps: the `flowmaps_config` configuration); the
    LLM methods ask the server of `llm` (an `eval.llm.client.LLMSettings`; default: local Ollama)."""
    if name not in choices:
        raise ValueError(f"unknown method {name!r}; choose from {', '.join(choices)}")
    roots = [checkpoints] if isinstance(checkpoints, (str, Path)) else list(checkpoints)
    if name in LLM_BUILDERS:
        from eval.llm.client import LLMSettings

        return LLM_BUILDERS[name](habit, data, roots, llm or LLMSettings())
    return BUILDERS[name](habit, data, roots, flowmaps_config)


__all__ = [
    "BUILDERS",
    "CHECKPOINT_ROOTS",
    "DISTRIBUTIONAL_CHOICES",
    "DISTRIBUTIONAL_METHODS",
    "EXPLORING_METHODS",
    "LLM_METHODS",
    "OBJNAV_METHODS",
    "TRAINING_ROOT",
    "Method",
    "OnlineMethod",
    "build_method",
]
