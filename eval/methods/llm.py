"""The LLM baselines. LLMPrior (distributional) and Naive LLM (ObjNav): the LLM ranks the home's
receptacles for the query (the paper's prompt, top T = 5 or 10); rank i gets mass proportional to
exp(-i) (rank-softmax, temperature 1). OSG+LLM and CEG+LLM: the LLM gives every receptacle a
probability (with the habit hint), which the OSG / CEG planners search with. A reply is repaired,
never trusted blindly (`prompts.parse_ranking`, `prompts.parse_probabilities`); the repairs are
counted in `repairs` for the run summary."""

from __future__ import annotations

from collections import Counter

import numpy as np

from eval.core.protocol import NUM_GOAL_SAMPLES, Query
from eval.llm.client import LLMClient
from eval.llm.prompts import parse_probabilities, parse_ranking, probability_prompt, ranking_prompt, receptacle_id
from eval.methods.base import Prediction, ReceptacleMethod, receptacle_goals
from eval.methods.priors import FreqPrior, build_freqprior
from eval.methods.registry import BuildContext, register


def rank_softmax(n: int, temperature: float = 1.0) -> np.ndarray:
    weights = np.exp(-np.arange(n) / temperature)
    return weights / weights.sum()


class LLMRanking(ReceptacleMethod):
    """The LLM's top-`top` receptacles as a distribution; FreqPrior's non-zero receptacles fill a short reply."""

    name = "llm_prior"
    top = 5
    fill_to_top = False  # a short reply is completed with FreqPrior's non-zero receptacles only

    def __init__(self, client: LLMClient, prior: FreqPrior):
        self.client, self.prior = client, prior
        self.checkpoints = prior.checkpoints
        self.repairs: Counter = Counter()
        self.replies: list[dict] = []  # prompt and reply of every query, for the logs

    def ranking(self, query: Query) -> list[int]:
        """Receptacle indices, most likely first."""
        ids = [receptacle_id(query, r.index) for r in query.home.receptacles]
        receptacles, p = self.prior.receptacle_probabilities(query)
        fallback = [
            ids[int(receptacles[k])] for k in sorted(range(len(p)), key=lambda k: (-p[k], receptacles[k])) if p[k] > 0
        ]
        prior_ids = set(fallback)
        if self.fill_to_top:  # then every other receptacle, by index
            fallback += [i for i in ids if i not in prior_ids]
        system, user = ranking_prompt(query, self.top)
        reply = self.client.ask(system, user)
        ranked, repairs = parse_ranking(reply, ids, fallback, self.top)
        if self.fill_to_top:
            completed = ranked[len(ranked) - repairs["completed"] :]
            repairs["completed_beyond_prior"] = sum(1 for i in completed if i not in prior_ids)
        self.repairs.update(repairs)
        self.replies.append({"prompt": user, "reply": reply, "repairs": repairs})
        return [ids.index(token) for token in ranked]

    def sample_many(self, queries: list[Query], k: int, rng: np.random.Generator) -> list[np.ndarray]:
        """Ask for every query's ranking first, `concurrency` requests in flight, then sample."""
        self.client.ask_many([ranking_prompt(query, self.top) for query in queries])
        return super().sample_many(queries, k, rng)

    def receptacle_probabilities(self, query: Query) -> tuple[np.ndarray, np.ndarray]:
        ranked = self.ranking(query)
        return np.array(ranked), rank_softmax(len(ranked))


class NaiveLLM(LLMRanking):
    """ObjNav: the LLM's top 10 receptacles are the goal sequence; a short reply is completed in FreqPrior's
    order, then with the receptacles FreqPrior gives no mass, by index (counted as completed, those also as
    completed_beyond_prior), so there are always 10 goals where the home has 10 receptacles."""

    name = "naive_llm"
    top = 10
    fill_to_top = True

    def goals(self, query, agent_xy, rng, n: int = NUM_GOAL_SAMPLES) -> Prediction:
        receptacles, p = self.receptacle_probabilities(query)
        order = {int(r): k for k, r in enumerate(receptacles)}  # the LLM's order, even on equal masses
        goals = receptacle_goals(query.home, receptacles, p, query.target_size)
        return Prediction(
            None, sorted(goals, key=lambda goal: order[goal.receptacle]), notes={"llm": [self.replies[-1]]}
        )


class LLMProbabilities(ReceptacleMethod):
    """The LLM's probability for every receptacle (normalised); FreqPrior's when the reply gives all zero.
    The planners ask once per re-plan: the client answers repeats of a prompt from memory."""

    name = "llm_probabilities"

    def __init__(self, client: LLMClient, prior: FreqPrior):
        self.client, self.prior = client, prior
        self.checkpoints = prior.checkpoints
        self.repairs: Counter = Counter()
        self._parsed: dict[str, tuple[np.ndarray, np.ndarray, dict]] = {}

    def _answer(self, query: Query) -> tuple[np.ndarray, np.ndarray, dict]:
        system, user = probability_prompt(query)
        if user not in self._parsed:
            ids = [receptacle_id(query, r.index) for r in query.home.receptacles]
            reply = self.client.ask(system, user)
            weights, repairs = parse_probabilities(reply, ids)
            p = np.array([weights[i] for i in ids])
            repairs["all_zero"] = int(p.sum() <= 0)
            self.repairs.update(repairs)
            receptacles, p = (
                self.prior.receptacle_probabilities(query) if p.sum() <= 0 else (np.arange(len(ids)), p / p.sum())
            )
            self._parsed[user] = receptacles, p, {"prompt": user, "reply": reply, "repairs": repairs}
            if len(self._parsed) > 256:
                self._parsed.pop(next(iter(self._parsed)))
        return self._parsed[user]

    def receptacle_probabilities(self, query: Query) -> tuple[np.ndarray, np.ndarray]:
        return self._answer(query)[:2]

    def notes(self, query: Query) -> dict:
        """The episode's LLM exchange (asked once per query; re-plans reuse the reply)."""
        return {"llm": [self._answer(query)[2]]}


def llm_client(context: BuildContext) -> LLMClient:
    """The client of the run's LLM settings (the `llm` option; default: local Ollama)."""
    from eval.llm.client import LLMSettings

    return LLMClient(context.option("llm") or LLMSettings())


@register("llm_prior", LLMRanking, tags=("distributional", "llm"), loads="an LLM server (--llm-url)", options=("llm",))
def build_llm_prior(context: BuildContext) -> LLMRanking:
    return LLMRanking(llm_client(context), build_freqprior(context))


@register("naive_llm", NaiveLLM, tags=("objnav", "llm"), loads="an LLM server (--llm-url)", options=("llm",))
def build_naive_llm(context: BuildContext) -> NaiveLLM:
    return NaiveLLM(llm_client(context), build_freqprior(context))


def _llm_scored_search(kind: str):
    from eval.methods.baselines import ScoredSearch

    @register(f"{kind}_llm", ScoredSearch, tags=("objnav", "llm"), loads="an LLM server (--llm-url)", options=("llm",))
    def build(context: BuildContext) -> ScoredSearch:
        return ScoredSearch(LLMProbabilities(llm_client(context), build_freqprior(context)), kind, "llm")

    return build


build_osg_llm, build_ceg_llm = _llm_scored_search("osg"), _llm_scored_search("ceg")
