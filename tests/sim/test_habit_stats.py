"""The habit statistics command."""

from __future__ import annotations

import json

from sim import habit_stats


def test_stats_command_prints_modes_and_draws_the_trajectories(tmp_path, capsys):
    """python -m sim.habit_stats: the table with posterior modes per horizon, JSON and the figure."""
    out, png = tmp_path / "stats.json", tmp_path / "habits.png"
    assert habit_stats.main(["--homes", "2", "--json", str(out), "--plot", str(png)]) == 0
    printed = capsys.readouterr().out
    assert "modes 168 h" in printed and "3 dynamic" in printed
    rows = json.loads(out.read_text())["habits"]
    for habit in ("1", "2", "3"):
        modes = [rows[habit][f"modes_{h}h"] for h in (1, 6, 24, 168)]
        assert all(1.0 <= m <= 5.0 for m in modes) and modes[0] < modes[-1], (habit, modes)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
