import json

import pytest

from eval import distributional

METHODS = ("freqprior", "oracle_posterior", "empirical_mean")


def _run(data_root, out, workers: int, methods=METHODS) -> tuple[dict, list[dict]]:
    """(summary.json's methods, rows.jsonl) of a run of `methods` on the tiny data set's two minival homes."""
    assert (
        distributional.main(
            [
                "--habit",
                "1",
                "--methods",
                ",".join(methods),
                "--data",
                str(data_root),
                "--out",
                str(out),
                "--workers",
                str(workers),
            ]
        )
        == 0
    )
    rows = [json.loads(r) for r in (out / "rows.jsonl").read_text().splitlines()]
    return json.loads((out / "summary.json").read_text())["methods"], rows


@pytest.fixture(scope="module")
def one_worker(data_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("one_worker")
    return out, *_run(data_root, out, 1)


def test_table_and_rows(one_worker):
    out, summary, rows = one_worker
    assert summary["oracle_posterior"]["Density"] > 0 and "Density" not in summary["empirical_mean"]
    assert summary["oracle_posterior"]["minFDE"] <= summary["empirical_mean"]["minFDE"]
    table = (out / "table.md").read_text()
    assert "| empirical_mean |" in table and "| minFDE |" in table
    per_method = {m: [(r["home"], r["object"]) for r in rows if r["method"] == m] for m in {r["method"] for r in rows}}
    assert len(per_method) == 3 and len({tuple(v) for v in per_method.values()}) == 1  # same queries for each
    assert len({home for home, _ in per_method["freqprior"]}) == 2


def test_results_do_not_depend_on_workers(one_worker, data_root, tmp_path):
    """FreqPrior on two workers (one home each) gives the numbers and rows it gives on one."""
    _, summary, rows = one_worker
    two_summary, two_rows = _run(data_root, tmp_path, 2, ["freqprior"])
    assert two_summary == {"freqprior": summary["freqprior"]}
    assert two_rows == [r for r in rows if r["method"] == "freqprior"]


@pytest.mark.slow
def test_every_method_gives_the_same_results_on_two_workers(one_worker, data_root, tmp_path):
    _, summary, rows = one_worker
    assert _run(data_root, tmp_path, 2) == (summary, rows)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--habit", "5"], "unknown habit '5'"),
        (["--methods", "homer_v2"], "unknown method 'homer_v2'"),
        (["--methods", "tap_lgx"], "'tap_lgx' cannot run the distributional protocol"),
        (["--methods", "flowmaps"], "no FlowMaps checkpoint"),
    ],
)
def test_bad_input(data_root, tmp_path, capsys, args, message):
    base = ["--data", str(data_root), "--checkpoints", str(tmp_path), "--out", str(tmp_path / "o")]
    assert distributional.main(base + args) == 2
    assert message in capsys.readouterr().err


def test_plot_figures(data_root, tmp_path):
    assert (
        distributional.main(
            [
                "--habit",
                "1",
                "--methods",
                "oracle_posterior",
                "--data",
                str(data_root),
                "--plot",
                "2",
                "--workers",
                "1",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    figures = sorted((tmp_path / "plots").glob("oracle_posterior_habit1_home1000000_*.png"))
    assert len(figures) == 2 and all(f.stat().st_size > 20_000 for f in figures)


def test_the_summary_names_what_it_loaded(one_worker, data_root):
    out, _, _ = one_worker
    record = json.loads((out / "summary.json").read_text())["provenance"]
    assert [c["path"] for c in record["checkpoints"]] == [str(data_root / "habit1" / "freq_prior.json")]
    assert record["options"]["methods"] == ",".join(METHODS) and "git_commit" in record["code"]


def test_an_output_path_that_is_a_file_is_one_line(data_root, tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert (
        distributional.main(
            [
                "--habit",
                "1",
                "--methods",
                "oracle_posterior",
                "--data",
                str(data_root),
                "--workers",
                "1",
                "--out",
                str(tmp_path / "file" / "out"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.startswith("error: cannot write the results under") and err.count("\n") == 1


def test_llm_prior_runs_against_a_server_with_its_requests_in_flight_together(data_root, tmp_path, llm_server):
    url, server = llm_server
    server.reply = lambda messages: "\n".join(
        line.split(":")[0].lstrip("- ") for line in messages[-1]["content"].splitlines() if line.startswith("- ")
    )
    server.delay_s = 0.01
    assert (
        distributional.main(
            [
                "--habit",
                "1",
                "--methods",
                "llm_prior",
                "--data",
                str(data_root),
                "--homes",
                "1",
                "--workers",
                "1",
                "--llm-url",
                url,
                "--llm-concurrency",
                "4",
                "--llm-cache",
                str(tmp_path / "cache.jsonl"),
                "--out",
                str(tmp_path / "out"),
            ]
        )
        == 0
    )
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())["methods"]["llm_prior"]
    assert summary["minFDE"] > 0 and 0 <= summary["Rec@1"] <= 1
    assert server.most_in_flight == 4 and len(server.requests) == len(
        (tmp_path / "cache.jsonl").read_text().splitlines()
    )
    repairs = summary["llm"]  # every reply lists all the receptacles: each one is cut to the top 5
    assert repairs["llm_replies"] == len(server.requests) == repairs["llm_replies_repaired"]
    assert repairs["llm_repairs"]["truncated"] > 0 and repairs["llm_repairs"]["unknown_id"] == 0


def test_the_belief_columns_rank_the_oracle_first_and_fewer_samples_miss_more(one_worker):
    out, summary, rows = one_worker
    oracle, prior = summary["oracle_posterior"], summary["freqprior"]
    assert oracle["LogLoss"] < prior["LogLoss"] and oracle["Brier"] < prior["Brier"]
    for values in (oracle, prior):
        assert values["minFDE@1"] >= values["minFDE@5"] >= values["minFDE@10"] >= values["minFDE"]
    assert "| LogLoss | Brier |" in (out / "table.md").read_text()
    assert all(0 <= r["Brier"] <= 2 and r["LogLoss"] >= 0 for r in rows)


def test_a_flowmaps_nfe_its_solver_cannot_use_is_one_line(data_root, tmp_path, capsys):
    args = ["--data", str(data_root), "--out", str(tmp_path / "o"), "--flowmaps-solver", "midpoint"]
    assert distributional.main(args + ["--flowmaps-nfe", "7"]) == 2
    err = capsys.readouterr().err
    assert "--flowmaps-solver midpoint with --flowmaps-nfe 7" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_a_test_split_run_records_its_split(tmp_path, monkeypatch):
    """--split test --homes 1: the first test home alone is generated; the rows, the summary, its configuration,
    the table and the default output's name say test; a configuration without a split is minival's."""
    from eval.core.provenance import REPOSITORY

    monkeypatch.chdir(tmp_path)
    args = ["--habit", "1", "--methods", "freqprior", "--split", "test", "--homes", "1", "--data", "data"]
    assert distributional.main(args + ["--workers", "1", "--checkpoints", str(REPOSITORY / "checkpoints")]) == 0
    assert [p.name for p in (tmp_path / "data").rglob("*.npz")] == ["2000000.npz"]
    (out,) = (tmp_path / "outputs" / "distributional").iterdir()
    assert out.name.endswith("_test")
    rows = [json.loads(r) for r in (out / "rows.jsonl").read_text().splitlines()]
    assert rows and {(r["split"], r["home"]) for r in rows} == {("test", 2_000_000)}
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["split"], summary["homes"], summary["home_seeds"]) == ("test", 1, {"1": [2_000_000]})
    assert distributional.DistributionalConfig.from_json(summary["config"]).split == "test"
    older = {k: v for k, v in summary["config"].items() if k not in ("split", "seeds")}
    assert distributional.DistributionalConfig.from_json(older).split == "minival"
    assert "### habit 1, test split" in (out / "table.md").read_text()


def test_a_minival_run_records_its_split_and_its_rows_name_none(one_worker, data_root):
    out, _, rows = one_worker
    summary = json.loads((out / "summary.json").read_text())
    assert summary["split"] == "minival" and summary["home_seeds"] == {"1": [1_000_000, 1_000_001]}
    assert summary["homes"] == 2 and not any("split" in r for r in rows)
