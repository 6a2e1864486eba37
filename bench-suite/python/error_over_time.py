"""Where in time a run's error lies: the plant-state error and the running
error of the performance index I_xr against a reference run, at a few
times of the horizon.

    S=10001
    cargo build --release -p bench-suite --bin scaling
    ./target/release/scaling simulate-one 47 paper 1 design47.json
    ./target/release/scaling simulate-tol 47 1e-12 $S 1 > ref.json
    ./target/release/scaling simulate-tol 47 1e-8 $S 1 > cbdo.json
    python3 bench-suite/python/scipy_closed_loop.py design47.json \
        --rtol 1e-8 --atol 1e-10 --samples $S > scipy.json
    python3 bench-suite/python/error_over_time.py ref.json cbdo.json scipy.json

Every file holds the plant state at the same equally spaced sample times
over [0, 10] s (`samples`, one row per time) and `I_xr`: the output of
`scaling simulate-tol` or of `scipy_closed_loop.py --samples`. For each
run it prints, at the listed times:

* `err`: max_k |x_k - x_ref,k| / max |x_ref| (the error `e_x` of the
  precision harness, but at one time instead of the largest over all);
* `rel`: the same relative to the state at that time, max_k |x_k -
  x_ref,k| / max_k |x_ref,k|;
* `dI`: the running error of the index, the trapezoidal integral of
  sum_k (x_k^2 - x_ref,k^2) from 0 to that time, divided by the
  reference's I_xr (at 10 s it approaches the run's `e_I`; the sampling
  is too coarse for it to match in every digit).

Needs numpy.
"""
import json
import sys

import numpy as np

MARKS = [0.001, 0.01, 0.02, 0.045, 0.1, 0.3, 1, 3, 10]


def load(path):
    with open(path) as f:
        v = json.load(f)
    return np.array(v["samples"], float), float(v["I_xr"])


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    ref, i_ref = load(sys.argv[1])
    t = np.linspace(0.0, 10.0, ref.shape[0])
    scale = np.abs(ref).max()
    now = np.abs(ref).max(axis=1)
    at = [min(np.searchsorted(t, m), len(t) - 1) for m in MARKS]
    print("t [s]    " + " ".join(f"{m:>9g}" for m in MARKS))
    print("|x_ref|  " + " ".join(f"{now[i]:9.2e}" for i in at))
    for path in sys.argv[2:]:
        x, i_x = load(path)
        if x.shape != ref.shape:
            sys.exit(f"{path}: {x.shape[0]} samples of {x.shape[1]} states, "
                     f"the reference has {ref.shape[0]} of {ref.shape[1]}")
        d = np.abs(x - ref).max(axis=1)
        g = (x ** 2 - ref ** 2).sum(axis=1)
        run = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(t))]) / i_ref
        print(f"{path}: e_x {d.max() / scale:.2e} at t = {t[d.argmax()]:.4g} s, "
              f"e_I {(i_x - i_ref) / i_ref:+.2e}")
        print("  err    " + " ".join(f"{d[i] / scale:9.1e}" for i in at))
        print("  rel    " + " ".join(f"{d[i] / now[i]:9.1e}" for i in at))
        print("  dI     " + " ".join(f"{run[i]:+9.1e}" for i in at))


if __name__ == "__main__":
    main()
