"""benchmarks/paired_minfde.py: the paired per-object minFDE difference of two methods."""

import importlib.util
import json
from pathlib import Path

import pytest

# benchmarks/ is scripts, not an installed package: load the module from its file.
_SPEC = importlib.util.spec_from_file_location(
    "paired_minfde", Path(__file__).resolve().parents[2] / "benchmarks" / "paired_minfde.py")
paired_minfde = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(paired_minfde)


def _rows(path: Path, values: dict[str, list[float]]) -> Path:
    lines = [json.dumps({"method": method, "habit": 1, "home": 7, "object": f"o{k}", "minFDE": value})
             for method, column in values.items() for k, value in enumerate(column)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_paired_difference_its_error_and_share(tmp_path, capsys):
    rows = _rows(tmp_path / "rows.jsonl", {"flowmaps": [0.1, 0.2, 0.5], "freqprior": [0.2, 0.4, 0.4]})
    assert paired_minfde.main([str(rows)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["objects"] == 3 and result["a_better_share"] == pytest.approx(2 / 3, abs=1e-3)
    assert result["a_minus_b_mean"] == pytest.approx(-0.2 / 3, abs=1e-4)
    assert result["standard_error"] == pytest.approx(0.15275 / 3 ** 0.5, abs=1e-4)  # sd of (-0.1, -0.2, 0.1)


def test_missing_file_or_method_is_a_one_line_error(tmp_path, capsys):
    assert paired_minfde.main([str(tmp_path / "none.jsonl")]) == 2
    rows = _rows(tmp_path / "rows.jsonl", {"flowmaps": [0.1, 0.2]})
    assert paired_minfde.main([str(rows)]) == 2
    assert "0 objects in common" in capsys.readouterr().err
