"""The plain-Python reference of MODEL.md section 3 that `cbdo cover` is
timed against (``bench-suite/python/cover_reference.py``) is the same
algorithm: it reproduces the shipped expected covers, made by an
independent implementation, key by key, and the package's cover."""

import json
import subprocess
import sys

import pytest

import cbdo
from conftest import GRIDS, ROOT, grid

SCRIPT = ROOT / "bench-suite" / "python" / "cover_reference.py"


@pytest.mark.parametrize("case", ["case14", "case57", "case118", "case300", "case1354pegase"])
def test_the_reference_reproduces_the_shipped_cover(tmp_path, case):
    phys, comm = grid(case)
    out = tmp_path / "cover.json"
    run = subprocess.run(
        [sys.executable, str(SCRIPT), str(phys), str(comm), "--out", str(out)],
        capture_output=True, text=True, check=True,
    )
    times = json.loads(run.stdout)
    assert times["whole_s"] >= times["solve_s"] > 0
    got = json.loads(out.read_text())
    want = json.loads((GRIDS / f"{case}.cover.json").read_text())
    for key in ["sets", "d", "valid", "pareto_moves", "merge_limit_hit",
                "phase1_sets", "merge_log", "similarity"]:
        assert got[key] == want[key], key
    assert got["sets"] == cbdo.cover(phys, comm)["sets"]
