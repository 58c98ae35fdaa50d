"""The ablation study's training queue: what waits for what, and failures stop their dependants."""

import sys

from flowmaps.ablations import Job, jobs, run
from flowmaps.configs import ABLATIONS, CONFIGS


def test_every_flow_waits_for_the_vae_it_uses(tmp_path):
    listed = {job.name: job for job in jobs([1, 2], tmp_path / "data", tmp_path / "runs")}
    assert len(listed) == 2 * (2 + 1 + len(ABLATIONS))
    assert listed["habit2/ablation+no_scene_class/flow"].after == ["habit2/ablation/vae"]
    assert listed["habit1/ablation+linear_bbox_emb/flow"].after == ["habit1/ablation+linear_bbox_emb/vae"]
    assert "--threads" in listed["habit1/ablation/flow"].command


def test_some_rows_train_with_the_vaes_they_need_only(tmp_path):
    names = [job.name for job in jobs([2], tmp_path / "data", tmp_path / "runs", ["no_type_emb", "no_scene_encoder"])]
    assert names == ["habit2/ablation/vae", "habit2/ablation+no_type_emb/flow", "habit2/ablation+no_scene_encoder/flow"]
    names = [job.name for job in jobs([1], tmp_path / "data", tmp_path / "runs", ["linear_bbox_emb"])]
    assert names == ["habit1/ablation+linear_bbox_emb/vae", "habit1/ablation+linear_bbox_emb/flow"]
    assert len(jobs([1], tmp_path / "data", tmp_path / "runs", ["base"])) == 2


def test_the_recipe_is_cpu_without_the_box_with_a_quarter_of_the_flow_steps():
    cpu, recipe = CONFIGS["cpu_without_box"](), CONFIGS["ablation"]()
    assert recipe.flow_training.iterations * 4 == cpu.flow_training.iterations
    assert recipe.vae == cpu.vae and recipe.network == cpu.network


def test_jobs_run_in_order_and_a_failure_stops_what_waits_for_it(tmp_path):
    order = tmp_path / "order.txt"

    def job(name, code, after=()):
        return Job(
            name,
            [sys.executable, "-c", f"open({str(order)!r}, 'a').write({name!r} + '\\n'); {code}"],
            tmp_path / f"{name}.log",
            list(after),
        )

    listed = [
        job("b", "", ["a"]),
        job("a", "import time; time.sleep(0.2)"),
        job("bad", "raise SystemExit(3)"),
        job("never", "", ["bad"]),
    ]
    assert run(listed, parallel=2) == 1
    ran = order.read_text().split()
    assert ran.index("a") < ran.index("b") and "bad" in ran and "never" not in ran


def test_with_the_shipped_vae_the_base_vae_rows_adopt_it_and_wait_for_nothing(tmp_path):
    listed = {
        job.name: job
        for job in jobs(
            [3],
            tmp_path / "data",
            tmp_path / "runs",
            ["base", "no_type_emb", "linear_bbox_emb"],
            shipped_vae=tmp_path / "ck",
        )
    }
    assert sorted(listed) == [
        "habit3/ablation+linear_bbox_emb/flow",
        "habit3/ablation+linear_bbox_emb/vae",
        "habit3/ablation+no_type_emb/flow",
        "habit3/ablation/flow",
    ]
    for name in ("habit3/ablation/flow", "habit3/ablation+no_type_emb/flow"):
        command = listed[name].command
        assert listed[name].after == [] and command[command.index("--vae-from") + 1] == str(
            tmp_path / "ck" / "habit3" / "cpu"
        )
    assert "--vae-from" not in listed["habit3/ablation+linear_bbox_emb/flow"].command
    assert listed["habit3/ablation+linear_bbox_emb/flow"].after == ["habit3/ablation+linear_bbox_emb/vae"]


def test_a_missing_shipped_checkpoint_is_one_line_of_error(tmp_path, capsys):
    from flowmaps.ablations import main

    assert main(["--habits", "2", "--shipped-vae", str(tmp_path), "--dry-run"]) == 2
    assert capsys.readouterr().err == f"error: no shipped cpu checkpoint for habit(s) [2] under {tmp_path}\n"
