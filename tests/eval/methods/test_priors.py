"""FreqPrior, OraclePosterior and EmpiricalMean."""

from sim.posterior import posterior

import numpy as np
import pytest

from eval.methods.priors import EmpiricalMean, FreqPrior, OraclePosterior


def test_samples_lie_on_compatible_surfaces(data_root, minival_query, on_a_surface):
    record, query = minival_query
    for method in (FreqPrior(data_root, 1), OraclePosterior()):
        samples = method.sample(query, 40, np.random.default_rng(0))
        assert samples.shape == (40, 3)
        for point in samples:
            assert on_a_surface(record.home, point, query.target_size), (method.name, point)


def test_oracle_goals_follow_the_posterior(minival_query):
    record, query = minival_query
    receptacles, p = posterior(record.home, 1, query.target_class, query.assignment, query.tau, query.tau_f)
    goals = OraclePosterior().goals(query, np.zeros(2), np.random.default_rng(0)).goals
    assert goals[0].receptacle == receptacles[np.argmax(p)]
    assert [g.mass for g in goals] == sorted([g.mass for g in goals], reverse=True)


def test_freqprior_probabilities_and_point_predictors(data_root, minival_query):
    _, query = minival_query
    receptacles, p = FreqPrior(data_root, 1).receptacle_probabilities(query)
    assert p.sum() == pytest.approx(1.0) and (p >= 0).all()
    point = EmpiricalMean().sample(query, 5, np.random.default_rng(0))
    assert point.shape == (5, 3) and np.allclose(point, point[0])
