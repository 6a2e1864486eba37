"""The agent runtime from Python against `cbdo run` (local transport):
the same summary and the same samples, bit for bit, faults included."""

import json

import numpy as np
import pytest

import cbdo
from conftest import grid, interrupted, read_json
from test_design_simulate import read_csv

TIMING = {"elapsed_s", "samples_per_second"}


@pytest.mark.parametrize("kw,flags", [
    ({"period": 1e-3}, ["--period", "1e-3"]),
    ({"period": 2e-3, "delay": 4e-3, "jitter": 2e-3, "loss": 0.2, "seed": 5,
      "crashes": ["3@1..2:warm", "5@0.5..1.5"], "observer": "discrete", "samples": 51},
     ["--period", "2e-3", "--delay", "4e-3", "--jitter", "2e-3", "--loss", "0.2", "--seed", "5",
      "--crash", "3@1..2:warm", "--crash", "5@0.5..1.5", "--observer", "discrete", "--samples", "51"]),
])
def test_run_is_the_clis_run(cli, tmp_path, kw, flags):
    phys, comm = grid("case14")
    d = cbdo.design(phys, comm, theta=7.0, t_end=2.0)
    path = tmp_path / "design.json"
    path.write_text(json.dumps(d))
    out = tmp_path / "run"
    code, _, err = cli("run", path, "--out", out, *flags)
    assert code == 0, err
    want = read_json(out / "summary.json")
    got = cbdo.run(d, **kw)
    for k, v in want.items():
        if k not in TIMING:
            assert got[k] == v, k
    _, traj = read_csv(out / "trajectory.csv")
    assert np.array_equal(got["t"], traj[:, 0]) and np.array_equal(got["x"], traj[:, 1:])
    assert got["x_c"].shape == got["x"].shape
    if kw.get("loss"):
        assert got["messages_lost"] > 0


def test_run_refuses_bad_options():
    phys, comm = grid("case14")
    d = cbdo.design(phys, comm, theta=7.0, t_end=1.0)
    with pytest.raises(ValueError, match="period"):
        cbdo.run(d, period=0.3)
    with pytest.raises(ValueError, match="crash"):
        cbdo.run(d, period=1e-2, crashes=["x@1..2"])
    with pytest.raises(ValueError, match="observer"):
        cbdo.run(d, period=1e-2, observer="kalman")


def test_ctrl_c_stops_a_long_run():
    code, err, stopped_in = interrupted("""
        import cbdo
        phys, comm = cbdo.generate(47, seed=1)
        d = cbdo.design(phys, comm, theta=15.0, t_end=100.0)
        print("ready", flush=True)
        cbdo.run(d, period=1e-4)
        print("finished", flush=True)
    """)
    assert "KeyboardInterrupt" in err
    assert code != 0
    assert stopped_in < 5.0
