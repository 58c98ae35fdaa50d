"""hour_prior: a method plug-in for the FlowMaps suite, the worked example of docs/methods.md.

A prior over receptacles conditioned on the hour of day of tau_f: FreqPrior's probabilities (the train
split's P(receptacle class | object class), restricted to the scene) reweighted by how often, in the
query's history up to tau, the object sat on each receptacle at the same hour of day as tau_f, within
+-2 h; add-one smoothed, so a receptacle never seen at that hour keeps its FreqPrior share.

    python eval/objnav.py --habit 1 --method hour_prior:build         # from a checkout, on PYTHONPATH
    python eval/objnav.py --habit 1 --method hour_prior               # installed: the entry point
"""

from __future__ import annotations

import numpy as np

from eval.core.protocol import Query
from eval.methods.base import ReceptacleMethod
from eval.methods.priors import FreqPrior
from eval.methods.registry import BuildContext

__version__ = "0.1"
HOURS_PER_DAY = 24
WINDOW_H = 2  # the hours of day within +-2 h of tau_f's count
SMOOTHING = 1.0  # added to every receptacle's count


class HourPrior(ReceptacleMethod):
    """FreqPrior reweighted by where the object was at tau_f's hour of day (+-2 h) up to tau."""

    name = "hour_prior"

    def __init__(self, prior: FreqPrior, window: int = WINDOW_H, smoothing: float = SMOOTHING):
        self.prior, self.window, self.smoothing = prior, window, smoothing
        self.checkpoints = tuple(prior.checkpoints)  # FreqPrior's table: the run's provenance records it

    def receptacle_probabilities(self, query: Query) -> tuple[np.ndarray, np.ndarray]:
        receptacles, p = self.prior.receptacle_probabilities(query)
        hours = np.arange(query.tau + 1) % HOURS_PER_DAY  # history_assignment's rows are the hours 0..tau
        gap = np.abs(hours - query.tau_f % HOURS_PER_DAY)
        same_hour = np.minimum(gap, HOURS_PER_DAY - gap) <= self.window
        places = query.history_assignment[same_hour, query.target]
        places = places[places >= 0]  # -1: not on a receptacle (carried)
        counts = np.bincount(places, minlength=len(query.home.receptacles))[receptacles]
        weights = p * (counts + self.smoothing)  # 0 where FreqPrior is 0 (the object does not fit there)
        return receptacles, weights / weights.sum()


def build(context: BuildContext) -> HourPrior:
    """The suite's one builder signature: the habit, the data set root and the checkpoint roots."""
    return HourPrior(FreqPrior(context.data, context.habit, list(context.checkpoints)))
