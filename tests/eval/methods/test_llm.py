"""LLMPrior and Naive LLM on the stand-in server: rank-softmax masses, FreqPrior completion, goal order."""

from sim.dataset import home_path, load_home, load_minival

import numpy as np
import pytest

from eval.core.protocol import query_at
from eval.llm.client import LLMClient, LLMSettings
from eval.llm.prompts import receptacle_id
from eval.methods.llm import LLMRanking, NaiveLLM, rank_softmax
from eval.methods.priors import FreqPrior


@pytest.fixture(scope="module")
def query(data_root):
    record = load_home(home_path(data_root, 1, "val", load_minival(data_root, 1)[0]))
    return query_at(record.home, 1, record.assignment, record.boxes, 0, 10, 40)


def test_the_ranking_becomes_rank_softmax_masses(llm_server, data_root, query):
    url, server = llm_server
    chosen = [3, 0, 7, 2, 4]
    server.reply = lambda messages: "\n".join(receptacle_id(query, r) for r in chosen)
    method = LLMRanking(LLMClient(LLMSettings(url=url)), FreqPrior(data_root, 1))
    receptacles, p = method.receptacle_probabilities(query)
    assert receptacles.tolist() == chosen and p == pytest.approx(rank_softmax(5))
    assert p[0] / p[1] == pytest.approx(np.e) and sum(method.repairs.values()) == 0
    samples = method.sample(query, 50, np.random.default_rng(0))
    assert samples.shape == (50, 3)


def test_a_useless_reply_is_completed_in_freqprior_order_and_counted(llm_server, data_root, query):
    url, server = llm_server
    server.reply = lambda messages: "I think it is probably in the kitchen."
    prior = FreqPrior(data_root, 1)
    method = NaiveLLM(LLMClient(LLMSettings(url=url)), prior)
    goals = method.goals(query, np.zeros(2), np.random.default_rng(0)).goals
    receptacles, p = prior.receptacle_probabilities(query)
    expected = [int(receptacles[k]) for k in sorted(range(len(p)), key=lambda k: (-p[k], receptacles[k])) if p[k] > 0]
    rest = [r.index for r in query.home.receptacles if r.index not in expected]  # no FreqPrior mass: by index
    assert len(query.home.receptacles) >= 10 and [g.receptacle for g in goals] == (expected + rest)[:10]
    assert method.repairs["unknown_id"] == 1 and method.repairs["completed"] == len(goals) == 10
    assert method.repairs["completed_beyond_prior"] == 10 - len(expected[:10])
    assert method.replies[-1]["reply"].startswith("I think")


def test_naive_llm_visits_the_receptacles_in_the_llms_order(llm_server, data_root, query):
    url, server = llm_server
    chosen = [8, 1, 5]
    server.reply = lambda messages: "\n".join(receptacle_id(query, r) for r in chosen)
    goals = NaiveLLM(LLMClient(LLMSettings(url=url)), FreqPrior(data_root, 1)).goals(query, np.zeros(2), None).goals
    assert [g.receptacle for g in goals][:3] == chosen and len(goals) <= 10
    assert [g.mass for g in goals] == sorted((g.mass for g in goals), reverse=True)


def test_ceg_llm_searches_with_the_llms_probabilities(llm_server, data_root, query):
    """The CEG planner with the LLM's p_i: the first goal maximises p / d; a visited receptacle is skipped."""
    from eval.llm.client import LLMSettings as Settings
    from eval.methods import build_method

    url, server = llm_server
    server.reply = lambda messages: f"{receptacle_id(query, 2)}\t0.7\n{receptacle_id(query, 5)}\t0.3"
    method = build_method("ceg_llm", 1, data_root, [data_root], {"llm": Settings(url=url)})
    assert method.name == "ceg_llm"
    first = method.next_goal(query, [], lambda point: 1.0)
    assert first.receptacle == 2 and first.mass == pytest.approx(0.7)
    second = method.next_goal(query, [2], lambda point: 1.0)
    assert second.receptacle == 5 and second.mass == pytest.approx(1.0)
    assert len(server.requests) == 1  # one prompt per query, asked once
    server.reply = lambda messages: "nothing useful"
    other = query.__class__(**{**query.__dict__, "tau_f": query.tau_f + 1})
    receptacles, p = method.prior.receptacle_probabilities(other)
    assert method.prior.repairs["all_zero"] == 1 and p.sum() == pytest.approx(1.0)
