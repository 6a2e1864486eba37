"""The paper's example script runs and draws its three figures."""

import pathlib
import subprocess
import sys

import pytest

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "examples" / "paper_example.py"


def test_paper_example_draws_its_figures(tmp_path):
    pytest.importorskip("matplotlib")
    p = subprocess.run([sys.executable, str(EXAMPLE), "--out", str(tmp_path), "--samples", "201"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.count("completed") == 3
    assert "traditional" in p.stdout and "after merging" in p.stdout
    import matplotlib.image as mpimg
    for name in ("trajectories.png", "convergence.png", "dimensions.png"):
        img = mpimg.imread(tmp_path / name)
        # not a blank page: many pixels differ from the background
        assert (img[..., :3].std(axis=2) > 0.05).mean() > 0.01, name
