"""cbdo.simulate from Python against `cbdo simulate`, side by side in one
run: the integration time (the summary's elapsed_s) and Python's whole call.

    python python/bench/compare_cli.py [--cli target/release/cbdo] [--nodes 1000] [--repeats 5]

Alternates the two, `--repeats` times each, on one design (the paper's
example on `cbdo generate`'s networks at theta = 7), and prints medians and
the ratio. Both record 10,001 samples by default: the CLI records at least
that many for its plots whatever --samples asks (part of its elapsed_s).
"""

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

import cbdo


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--cli", default="target/release/cbdo")
    p.add_argument("--nodes", type=int, default=1000)
    p.add_argument("--theta", type=float, default=7.0)
    p.add_argument("--repeats", type=int, default=5)
    # 10,001 samples: the grid the CLI records anyway for its plots, so
    # that both runs do the same work
    p.add_argument("--samples", type=int, default=10001)
    a = p.parse_args()
    phys, comm = cbdo.generate(a.nodes, seed=1)
    d = cbdo.design(phys, comm, theta=a.theta)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "design.json")
        with open(path, "w") as f:
            json.dump(d, f)
        cli, py, py_wall = [], [], []
        for _ in range(a.repeats):
            out = os.path.join(tmp, "run")
            subprocess.run([a.cli, "simulate", path, "--out", out, "--samples", str(a.samples)],
                           check=True, capture_output=True)
            with open(os.path.join(out, "summary.json")) as f:
                s = json.load(f)
            cli.append(s["elapsed_s"])
            t0 = time.perf_counter()
            r = cbdo.simulate(d, samples=a.samples)
            py_wall.append(time.perf_counter() - t0)
            py.append(r["elapsed_s"])
            assert r["I_xr"] == s["I_xr"], "the two runs differ"
    mc, mp, mw = (statistics.median(v) for v in (cli, py, py_wall))
    print(f"{a.nodes} nodes, theta = {a.theta:g}, {r['states']} states, {a.samples} samples, {a.repeats} runs each")
    print(f"integration (elapsed_s): cbdo simulate {mc * 1e3:.1f} ms, cbdo.simulate {mp * 1e3:.1f} ms, "
          f"Python / CLI = {mp / mc:.3f}")
    print(f"cbdo.simulate whole call: {mw * 1e3:.1f} ms ({(mw / mp - 1) * 100:+.1f} % over its integration)")


if __name__ == "__main__":
    main()
