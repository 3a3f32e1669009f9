"""benchmarks/compare_results.py: the same table compares equal; a changed outcome or metric is found."""

import csv
import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("compare_results", ROOT / "benchmarks" / "compare_results.py")
cr = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cr)

QUICK = ROOT / "benchmarks" / "results" / "quick" / "results.csv"


def _write(path, rows):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _rows():
    with open(QUICK, newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_table_equals_itself(tmp_path):
    assert cr.main([str(QUICK), str(QUICK)]) == 0


@pytest.mark.parametrize(("col", "value", "expected"), [
    ("success", "flip", "success"),
    ("com_rms_m", None, "com_rms_m"),  # None: scaled by 1 + 1e-5
])
def test_a_changed_cell_is_reported(tmp_path, col, value, expected, capsys):
    rows = _rows()
    if value == "flip":
        value = "False" if rows[3][col] == "True" else "True"
    rows[3][col] = value if value is not None else repr(float(rows[3][col]) * (1 + 1e-5))
    _write(tmp_path / "new.csv", rows)
    assert cr.main([str(QUICK), str(tmp_path / "new.csv")]) == 1
    out = capsys.readouterr().out
    assert expected in out and "1 differ" in out


def test_timings_are_not_compared_and_a_missing_cell_is(tmp_path, capsys):
    rows = _rows()
    rows[0]["step_us_median"] = "1"
    _write(tmp_path / "new.csv", rows[:-1])
    assert cr.main([str(QUICK), str(tmp_path / "new.csv")]) == 1
    out = capsys.readouterr().out
    assert "missing in the new table" in out and "step_us" not in out
