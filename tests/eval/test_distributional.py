import json

import pytest

from eval import distributional
from eval.protocol import query_pairs


@pytest.fixture(scope="module")
def data_root(tmp_path_factory, tiny_data):
    return tiny_data(tmp_path_factory.mktemp("data"))


def test_protocol_pairs():
    pairs = query_pairs(672)
    assert len(pairs) == 30 and len(set(pairs)) == 30
    assert all(0 <= tau < tau_f <= 671 for tau, tau_f in pairs)
    assert pairs[0][0] == 0


def test_table_rows_and_determinism(data_root, tmp_path):
    args = ["--habit", "1", "--methods", "freqprior,oracle_posterior,empirical_mean", "--data", str(data_root)]
    assert distributional.main(args + ["--out", str(tmp_path / "a"), "--workers", "1"]) == 0
    assert distributional.main(args + ["--out", str(tmp_path / "b"), "--workers", "2"]) == 0  # same numbers
    a = json.loads((tmp_path / "a" / "summary.json").read_text())["methods"]
    b = json.loads((tmp_path / "b" / "summary.json").read_text())["methods"]
    assert a == b
    assert a["oracle_posterior"]["Density"] > 0 and "Density" not in a["empirical_mean"]
    assert a["oracle_posterior"]["minFDE"] <= a["empirical_mean"]["minFDE"]
    table = (tmp_path / "a" / "table.md").read_text()
    assert "| empirical_mean |" in table and "| minFDE |" in table
    rows = [json.loads(r) for r in (tmp_path / "a" / "rows.jsonl").read_text().splitlines()]
    per_method = {m: [(r["home"], r["object"]) for r in rows if r["method"] == m] for m in {r["method"] for r in rows}}
    assert len(per_method) == 3 and len({tuple(v) for v in per_method.values()}) == 1  # same queries for each
    assert len({home for home, _ in per_method["freqprior"]}) == 2


@pytest.mark.parametrize("args, message", [
    (["--habit", "5"], "unknown habit '5'"),
    (["--methods", "homer"], "unknown method 'homer'"),
    (["--methods", "flowmaps"], "no FlowMaps checkpoint"),
])
def test_bad_input(data_root, tmp_path, capsys, args, message):
    base = ["--data", str(data_root), "--checkpoints", str(tmp_path), "--out", str(tmp_path / "o")]
    assert distributional.main(base + args) == 2
    assert message in capsys.readouterr().err


def test_plot_figures(data_root, tmp_path):
    assert distributional.main(["--habit", "1", "--methods", "oracle_posterior", "--data", str(data_root),
                                "--plot", "2", "--workers", "1", "--out", str(tmp_path)]) == 0
    figures = sorted((tmp_path / "plots").glob("oracle_posterior_habit1_home1000000_*.png"))
    assert len(figures) == 2 and all(f.stat().st_size > 20_000 for f in figures)
