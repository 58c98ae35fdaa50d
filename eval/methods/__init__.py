"""Methods behind one interface (`eval.methods.base.Method`), built by name."""

from __future__ import annotations

from pathlib import Path

from eval.methods.base import Method, Query, query_at

DISTRIBUTIONAL_METHODS = ("flowmaps", "freqprior", "empirical_mean", "mean_flowmaps", "oracle_posterior")


def build_method(name: str, habit: int, data: Path, checkpoints: Path, flowmaps_config: str = "cpu") -> Method:
    """A method by name; FlowMaps-based ones need a trained checkpoint of the habit (`flowmaps_config`)."""
    from eval.methods.flowmaps_method import FlowMaps, MeanFlowMaps, find_checkpoint
    from eval.methods.priors import EmpiricalMean, FreqPrior, OraclePosterior

    if name == "flowmaps":
        return FlowMaps(find_checkpoint(checkpoints, habit, flowmaps_config))
    if name == "mean_flowmaps":
        return MeanFlowMaps(FlowMaps(find_checkpoint(checkpoints, habit, flowmaps_config)))
    if name == "freqprior":
        return FreqPrior(data, habit, checkpoints)
    if name == "oracle_posterior":
        return OraclePosterior()
    if name == "empirical_mean":
        return EmpiricalMean()
    raise ValueError(f"unknown method {name!r}; choose from {', '.join(DISTRIBUTIONAL_METHODS)}")


__all__ = ["DISTRIBUTIONAL_METHODS", "Method", "Query", "build_method", "query_at"]
