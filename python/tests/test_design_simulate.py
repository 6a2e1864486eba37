"""Designs and simulations from Python against the command-line program:
the same design file, and the same numbers bit for bit."""

import copy
import csv
import os
import threading
import time

import numpy as np
import pytest

import cbdo
from conftest import grid, interrupted, read_json


def without_provenance(d):
    d = dict(d)
    d.pop("provenance", None)
    return d


@pytest.mark.parametrize("case,args,flags", [
    ("case14", {"theta": 15.0}, []),
    ("case30", {"theta": 7.0, "seed": 4, "cover": "pair-merge", "gamma": 2000.0},
     ["--theta", 7, "--seed", 4, "--cover", "pair-merge", "--gamma", 2000]),
    ("case14", {"theta": 5.0, "controller": "lqr", "lqr_q": 2.0},
     ["--theta", 5, "--controller", "lqr", "--lqr-q", 2]),
    ("case14", {"theta": 5.0, "adaptive": (10.0, 0.5)},
     ["--theta", 5, "--adaptive", "10:0.5"]),
])
def test_design_is_the_clis_file(cli, tmp_path, case, args, flags):
    phys, comm = grid(case)
    out = tmp_path / "design.json"
    if not flags:
        flags = ["--theta", args["theta"]]
    code, _, err = cli("design", "--physical", phys, "--comm", comm, "--out", out, *flags)
    assert code == 0, err
    want = read_json(out)
    got = cbdo.design(phys, comm, **args)
    assert without_provenance(got) == without_provenance(want)
    assert got["provenance"]["controller"] == want["provenance"]["controller"]
    assert got["format"] == "cbdo-design/1"


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(v) for v in r] for r in rows[1:]])


@pytest.mark.parametrize("samples", [201, 7])
def test_simulate_is_the_clis_run_bit_for_bit(cli, tmp_path, samples):
    phys, comm = grid("case14")
    d = cbdo.design(phys, comm, theta=7.0)
    path = tmp_path / "design.json"
    path.write_text(__import__("json").dumps(d))
    out = tmp_path / "run"
    code, _, err = cli("simulate", path, "--out", out, "--samples", samples)
    assert code == 0, err
    want = read_json(out / "summary.json")
    got = cbdo.simulate(d, samples=samples)
    for key in ("status", "t_stop", "I_xr", "I_xc", "gap", "observer_error_final", "states", "integrator"):
        assert got[key] == want[key], key
    head, traj = read_csv(out / "trajectory.csv")
    assert head[0] == "t" and len(head) == 1 + got["x"].shape[1]
    assert np.array_equal(got["t"], traj[:, 0])
    assert np.array_equal(got["x"], traj[:, 1:])
    _, err_csv = read_csv(out / "observer_error.csv")
    assert np.array_equal(got["observer_error"], err_csv[:, 1])
    assert got["x"].shape == (samples, 28) and got["x"].dtype == np.float64
    # a path gives the same run as the dict
    again = cbdo.simulate(path, samples=samples)
    assert again["I_xr"] == got["I_xr"] and np.array_equal(again["x"], got["x"])


def test_a_diverged_run_is_a_status():
    phys, comm = grid("case14")
    d = cbdo.design(phys, comm, theta=7.0)
    bad = copy.deepcopy(d)
    for b in bad["A"]:
        if b["i"] == b["j"]:
            b["value"] = (-np.asarray(b["value"]) + 3.0 * np.eye(2)).tolist()
    r = cbdo.simulate(bad)
    assert r["status"] == "diverged"
    assert r["t_stop"] < d["t_end"] and r["divergence"]["value"] != 0
    assert len(r["t"]) == r["x"].shape[0] < 201


def test_bad_designs_raise_value_errors_naming_the_key(cli, tmp_path):
    phys, comm = grid("case14")
    d = cbdo.design(phys, comm, theta=7.0)
    broken = dict(d)
    del broken["coupling"]
    path = tmp_path / "broken.json"
    path.write_text(__import__("json").dumps(broken))
    code, _, err = cli("simulate", path, "--out", tmp_path / "o")
    assert code != 0
    with pytest.raises(ValueError, match="coupling") as e:
        cbdo.simulate(broken)
    # the CLI's message, after the file's name
    assert err.strip().endswith(str(e.value).removeprefix("design: "))
    with pytest.raises(ValueError, match="samples"):
        cbdo.simulate(d, samples=1)
    with pytest.raises(ValueError, match="rtol"):
        cbdo.simulate(d, rtol=0.0)
    with pytest.raises(ValueError, match="method"):
        cbdo.simulate(d, method="euler")
    with pytest.raises(TypeError):
        cbdo.simulate(3)
    with pytest.raises(ValueError, match="missing.json"):
        cbdo.simulate(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="theta"):
        cbdo.design(phys, comm, theta=0.5)
    with pytest.raises(ValueError, match="cover"):
        cbdo.design(phys, comm, cover="best")
    with pytest.raises(ValueError, match="localized-lqr:K"):
        cbdo.design(phys, comm, controller="lqr2")


def test_to_statespace_is_the_plant():
    control = pytest.importorskip("control")
    phys, comm = grid("case14")
    d = cbdo.design(phys, comm, theta=7.0)
    sys_ = cbdo.to_statespace(d)
    A, B, C, K = cbdo.plant_matrices(d)
    assert np.array_equal(np.asarray(sys_.A), A) and sys_.nstates == 28
    assert np.max(np.linalg.eigvals(A + B @ K).real) < 0


def test_plant_matrices_rebuild_the_blocks():
    phys, comm = grid("case14")
    d = cbdo.design(phys, comm, theta=7.0)
    A, B, C, K = cbdo.plant_matrices(d)
    assert A.shape == (28, 28) and B.shape == (28, 14) and C.shape == (14, 28)
    # the centralized loop u = K x is stable (MODEL.md section 7)
    assert np.max(np.linalg.eigvals(A + B @ K).real) < 0
    blk = d["A"][0]
    i, j = blk["i"], blk["j"]
    assert np.array_equal(A[2 * i:2 * i + 2, 2 * j:2 * j + 2], np.asarray(blk["value"]))


def test_simulate_releases_the_gil():
    phys, comm = cbdo.generate(300, seed=2)
    d = cbdo.design(phys, comm, theta=7.0)
    ticks = []
    done = threading.Event()

    def run():
        cbdo.simulate(d, samples=11)
        done.set()

    t = threading.Thread(target=run)
    t.start()
    while not done.is_set():
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    t.join()
    # the main thread kept running while the simulation went on
    assert len(ticks) > 20


def test_ctrl_c_stops_a_long_simulation():
    code, err, stopped_in = interrupted("""
        import sys, cbdo
        phys, comm = cbdo.generate(47, seed=1)
        d = cbdo.design(phys, comm, theta=15.0)
        print("ready", flush=True)
        cbdo.simulate(d, method="rk4", rk4_step=1e-7)
        print("finished", flush=True)
    """)
    assert "KeyboardInterrupt" in err
    assert code != 0
    assert stopped_in < 5.0


def test_adaptive_coupling_reports_its_gains():
    phys, comm = grid("case14")
    d = cbdo.design(phys, comm, theta=5.0, adaptive=10.0)
    assert d["adaptive"] == {"kappa": 10.0, "g0": 0.0}
    r = cbdo.simulate(d, samples=11)
    members = sum(len(s) for s in d["cover"])
    assert r["adaptive_gains"] == members
    assert r["adaptive_gain_max"] >= r["adaptive_gain_mean"] > 0.0
    assert "adaptive_gain_max" not in cbdo.simulate(cbdo.design(phys, comm, theta=5.0), samples=11)
    with pytest.raises(ValueError, match="adaptive: kappa must be in"):
        cbdo.design(phys, comm, adaptive=0.0)
    with pytest.raises(ValueError, match="adaptive coupling"):
        cbdo.run(d, period=1e-3)


def test_the_exponential_method_agrees_with_the_bdf():
    phys, comm = grid("case14")
    d = cbdo.design(phys, comm, theta=6.0)
    a = cbdo.simulate(d, method="bdf")
    b = cbdo.simulate(d)
    assert abs(b["I_xr"] - a["I_xr"]) <= 1e-7 * abs(a["I_xr"])
    assert np.abs(b["x"] - a["x"]).max() <= 1e-6 * np.abs(a["x"]).max()
    assert a["integrator"]["exponential_spans"] == 0
    assert b["integrator"]["exponential_spans"] >= 1
