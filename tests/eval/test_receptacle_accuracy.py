"""eval/receptacle_accuracy.py: the tie rule, the rows beside the method, the result file, the one-line errors."""

import dataclasses
import json
import math

from sim.dataset import home_path, load_home, load_minival
from sim.posterior import posterior

import numpy as np
import pytest
import torch

from eval.core.protocol import query_at, query_pairs
from eval.env.belief_search import floored
from eval.methods.base import ReceptacleMethod
from eval.methods.homer import train as train_homer
from eval.methods.priors import FreqPrior
from eval.methods.sgm import SGMConfig
from eval.methods.sgm import train as train_sgm
from eval.receptacle_accuracy import HORIZON_BUCKETS, RECEPTACLE_METHODS, accuracy, main, rank_of, ranked_receptacles


@pytest.fixture(scope="module")
def setup(tmp_path_factory, tiny_data):
    """A tiny data set, and HOMER and SGM checkpoints trained for two steps under one checkpoint root."""
    torch.set_num_threads(1)
    root = tiny_data(tmp_path_factory.mktemp("data"))
    checkpoints = tmp_path_factory.mktemp("checkpoints")
    train_homer(root, 1, checkpoints, steps=2, batch_homes=2, progress=False)
    tiny_sgm = dataclasses.replace(SGMConfig(), steps=2, graphs_per_batch=2)
    train_sgm(root, 1, tiny_sgm, checkpoints / "habit1" / "sgm", progress=False, pool_size=2)
    record = load_home(home_path(root, 1, "val", load_minival(root, 1)[0]))
    return root, checkpoints, record


def _queries(record, habit=1):
    pairs = query_pairs(len(record.assignment))
    return [
        query_at(record.home, habit, record.assignment, record.boxes, target, tau, tau_f)
        for target in range(len(record.home.objects))
        for tau, tau_f in pairs
    ]


class Fixed(ReceptacleMethod):
    """The same probabilities for every query."""

    name = "fixed"

    def __init__(self, receptacles, p):
        self.answer = (np.asarray(receptacles), np.asarray(p, dtype=float))

    def receptacle_probabilities(self, query):
        return self.answer


def test_ties_go_to_the_lower_index_and_zero_probability_is_never_ranked(setup):
    _, _, record = setup
    query = _queries(record)[0]
    method = Fixed([0, 1, 2, 3, 4, 5, 6], [0.1, 0.3, 0.0, 0.3, 0.1, 0.2, 0.0])
    (ranking,) = ranked_receptacles(method, [query], np.random.default_rng(0))
    assert ranking == [1, 3, 5, 0, 4]  # top-5 depth: 0.3 (1 before 3), 0.2, 0.1 (0 before 4)
    assert rank_of(ranking, 3) == 1 and rank_of(ranking, 4) == 4
    assert rank_of(ranking, 2) == math.inf  # probability 0: a miss even at K = 5
    (short,) = ranked_receptacles(Fixed([0, 1, 2], [0.0, 1.0, 0.0]), [query], np.random.default_rng(0))
    assert short == [1]


def test_homer_beside_the_references(setup, tmp_path, capsys):
    root, checkpoints, record = setup
    out = tmp_path / "homer.json"
    assert (
        main(
            [
                "--habit",
                "1",
                "--method",
                "homer",
                "--data",
                str(root),
                "--checkpoints",
                str(checkpoints),
                "--homes",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    result = json.loads(out.read_text())
    queries = _queries(record)
    assert list(result["methods"]) == ["homer", "freqprior", "last_seen", "oracle_posterior"]
    assert (result["habit"], result["method"], result["homes"], result["queries"]) == (1, "homer", 1, len(queries))
    assert result["checkpoint"] == str(checkpoints / "habit1" / "homer") and result["checkpoint_step"] == 2
    assert result["config"]["kind"] == "homer" and "rng_state" not in result["training"]
    assert sum(b["queries"] for b in result["by_horizon"].values()) == len(queries)
    assert list(result["by_horizon"]) == [label for label, _, _ in HORIZON_BUCKETS]

    # The reference rows, recomputed here from their definitions on the same queries.
    truth = np.array([record.assignment[q.tau_f, q.target] for q in queries])
    stayed = np.array([record.assignment[q.tau, q.target] for q in queries]) == truth
    assert result["methods"]["last_seen"]["top1"] == pytest.approx(stayed.mean())  # last seen = where it was at tau
    prior = FreqPrior(root, 1)
    freq_best = [int(np.argmax(prior.receptacle_probabilities(q)[1])) for q in queries]  # argmax: lowest index on ties
    assert result["methods"]["freqprior"]["top1"] == pytest.approx(np.mean(freq_best == truth))
    oracle_top5 = []
    for q, t in zip(queries, truth):
        receptacles, p = posterior(q.home, 1, q.target_class, q.assignment, q.tau, q.tau_f)
        receptacles, p = np.asarray(receptacles), np.asarray(p)
        p_true = p[receptacles == t].sum()
        better = np.sum(p > p_true) + np.sum((p == p_true) & (receptacles < t))
        oracle_top5.append(p_true > 0 and better < 5)
    assert result["methods"]["oracle_posterior"]["top5"] == pytest.approx(np.mean(oracle_top5))
    # The beliefs' scores: FreqPrior's floored probabilities on the true receptacle, where the object rests on one.
    on_top = [(q, int(t)) for q, t in zip(queries, truth) if t >= 0]
    masses = [floored(q.home, prior.belief(q, None), q.target_size) for q, _ in on_top]
    assert result["methods"]["freqprior"]["LogLoss"] == pytest.approx(
        np.mean([-np.log(m[t]) for m, (_, t) in zip(masses, on_top)])
    )
    brier = [sum(v * v for r, v in m.items() if r != t) + (1 - m[t]) ** 2 for m, (_, t) in zip(masses, on_top)]
    assert result["methods"]["freqprior"]["Brier"] == pytest.approx(np.mean(brier))
    for name, scores in result["methods"].items():
        assert 0 <= scores["top1"] <= scores["top5"] <= 1 and scores["seconds"] >= 0
        assert scores["LogLoss"] >= 0 and 0 <= scores["Brier"] <= 2
        short = result["by_horizon"]["<=24h"]
        assert 0 <= short[name]["top1"] <= short[name]["top5"] <= 1
    printed = capsys.readouterr().out
    assert "| homer |" in printed and "| oracle_posterior |" in printed and str(out) in printed


def test_sgm_batched_answers_rank_like_single_ones(setup):
    root, checkpoints, record = setup
    result = accuracy("sgm", 1, root, [checkpoints], homes=1, progress=False)
    assert list(result["methods"]) == ["sgm", "freqprior", "last_seen", "oracle_posterior"]
    assert result["checkpoint"] == str(checkpoints / "habit1" / "sgm") and result["config"]["method"] == "sgm"
    from eval.methods import build_method

    sgm = build_method("sgm", 1, root, [checkpoints])
    queries = _queries(record)[:40]
    batched = ranked_receptacles(sgm, queries, np.random.default_rng(0))
    for query, ranking in zip(queries, batched):
        receptacles, p = sgm.receptacle_probabilities(query)
        order = sorted(range(len(receptacles)), key=lambda k: (-p[k], receptacles[k]))
        assert ranking == [int(receptacles[k]) for k in order[:5]]
    truth = [int(record.assignment[q.tau_f, q.target]) for q in _queries(record)]
    ranks = [rank_of(r, t) for r, t in zip(ranked_receptacles(sgm, _queries(record), np.random.default_rng(0)), truth)]
    assert result["methods"]["sgm"]["top1"] == pytest.approx(np.mean(np.array(ranks) < 1))
    assert result["methods"]["sgm"]["top5"] == pytest.approx(np.mean(np.array(ranks) < 5))


def test_a_reference_method_is_listed_once(setup):
    root, checkpoints, _ = setup
    result = accuracy("freqprior", 1, root, [checkpoints], homes=1, progress=False)
    assert list(result["methods"]) == ["freqprior", "last_seen", "oracle_posterior"]
    assert result["checkpoint"] is None and result["checkpoint_step"] is None
    assert set(RECEPTACLE_METHODS) == {"homer", "sgm", "freqprior", "last_seen", "oracle_posterior"}


def test_default_out_and_checkpoint_roots(setup, tmp_path, monkeypatch):
    root, checkpoints, _ = setup
    (tmp_path / "checkpoints").symlink_to(checkpoints)  # the default roots: checkpoints/, then runs/
    monkeypatch.chdir(tmp_path)
    assert main(["--habit", "1", "--method", "homer", "--data", str(root), "--homes", "1"]) == 0
    result = json.loads((tmp_path / "benchmarks" / "results" / "receptacle_accuracy_habit1_homer.json").read_text())
    assert result["checkpoint"] == "checkpoints/habit1/homer"


def test_a_test_split_run_records_its_split_and_has_a_file_of_its_own(setup, tmp_path, monkeypatch):
    """--split test --homes 1: the first test home alone, the split and the homes in the result and its
    configuration, and a default result file that is not the minival run's."""
    from eval.core.provenance import REPOSITORY

    monkeypatch.chdir(tmp_path)
    args = ["--habit", "1", "--method", "freqprior", "--split", "test", "--homes", "1", "--data", "data"]
    assert main(args + ["--checkpoints", str(REPOSITORY / "checkpoints")]) == 0
    assert [p.name for p in (tmp_path / "data").rglob("*.npz")] == ["2000000.npz"]
    (written,) = (tmp_path / "benchmarks" / "results").iterdir()
    assert written.name == "receptacle_accuracy_habit1_freqprior_test.json"
    result = json.loads(written.read_text())
    assert (result["split"], result["homes"], result["home_seeds"]) == ("test", 1, [2_000_000])
    assert result["run_config"]["split"] == "test" and result["queries"] > 0


def test_errors_are_one_line(setup, tmp_path, capsys):
    root, checkpoints, _ = setup
    trained, none = ["--checkpoints", str(checkpoints)], ["--checkpoints", str(tmp_path / "none")]
    cases = [
        (["--method", "flowmaps", *trained], "flowmaps does not rank receptacles"),
        (["--method", "homer", "--habit", "4", *trained], "unknown habit 4"),
        (["--method", "homer", *none], "no HOMER checkpoint for habit 1"),
        (["--method", "sgm", *none], "python -m eval.methods.sgm train --habit 1"),
        (["--method", "freqprior", "--data", str(tmp_path / "no_data"), *none], "freq_prior.json: missing"),
        (["--method", "homer", "--homes", "0", *trained], "--homes must be a positive integer"),
    ]
    for extra, message in cases:
        args = ["--habit", "1", "--data", str(root), "--out", str(tmp_path / "r.json")]
        assert main(args + extra) == 2, extra
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "no_data").exists()
    broken = tmp_path / "broken" / "habit1" / "homer"
    broken.mkdir(parents=True)
    (broken / "checkpoint.json").write_text("{not json")
    assert (
        main(
            [
                "--habit",
                "1",
                "--method",
                "homer",
                "--data",
                str(root),
                "--checkpoints",
                str(tmp_path / "broken"),
                "--out",
                str(tmp_path / "r.json"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.startswith("error: ") and str(broken) in err and len(err.strip().splitlines()) == 1, err
