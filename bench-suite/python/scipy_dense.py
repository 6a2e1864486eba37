"""scipy's dense Lyapunov and Riccati solvers on the matrices of the
`scaling dense` harness (same closed-form entries, no RNG), for the
side-by-side comparison.

    python3 scipy_dense.py N lyap|dlyap|care|dare

Prints one JSON line: the solve time (best of three up to n = 500, one
run above, as the Rust side does) and the residual relative to the data
(the definition of observer_design::toolbox).
"""
import json
import sys
import time

import numpy as np
import scipy.linalg as sl


def matrices(n):
    i = np.arange(n)[:, None]
    j = np.arange(n)[None, :]
    m = np.sin(0.7 * i + 1.3 * j + 0.1 * i * j) / np.sqrt(n)
    k = np.arange(max(1, n // 10))[None, :]
    m_b = np.sin(0.3 * i + 2.1 * k + 0.17 * i * k)
    return m, m_b


def problem(n, what):
    """(function, residual) for one problem, as in scaling.rs."""
    m, b = matrices(n)
    q = np.eye(n)
    r = np.eye(b.shape[1])
    nrm = np.linalg.norm
    if what == "lyap":
        a = m - 3.0 * np.eye(n)

        def res(x):
            return nrm(a @ x + x @ a.T + q) / (2 * nrm(a) * nrm(x) + nrm(q))

        return (lambda: sl.solve_continuous_lyapunov(a, -q)), res
    if what == "dlyap":
        a = m * (0.9 / np.max(np.abs(np.linalg.eigvals(m))))

        def res(x):
            return nrm(a @ x @ a.T - x + q) / (nrm(a) ** 2 * nrm(x) + nrm(x) + nrm(q))

        return (lambda: sl.solve_discrete_lyapunov(a, q)), res
    if what == "care":
        a = m

        def res(x):
            g = b @ np.linalg.solve(r, b.T)
            rr = a.T @ x + x @ a - x @ g @ x + q
            return nrm(rr) / (2 * nrm(a) * nrm(x) + nrm(x) ** 2 * nrm(g) + nrm(q))

        return (lambda: sl.solve_continuous_are(a, b, q, r)), res
    a = m

    def res(x):
        k = np.linalg.solve(r + b.T @ x @ b, b.T @ x @ a)
        corr = a.T @ x @ b @ k
        rr = a.T @ x @ a - x - corr + q
        return nrm(rr) / (nrm(a) ** 2 * nrm(x) + nrm(x) + nrm(corr) + nrm(q))

    return (lambda: sl.solve_discrete_are(a, b, q, r)), res


def main():
    n = int(sys.argv[1])
    what = sys.argv[2] if len(sys.argv) > 2 else "lyap"
    solve, res = problem(n, what)
    t = float("inf")
    for _ in range(3 if n <= 500 else 1):
        t0 = time.perf_counter()
        x = solve()
        t = min(t, time.perf_counter() - t0)
    print(json.dumps({"n": n, "problem": what, "seconds": t, "residual": float(res(x))}))


if __name__ == "__main__":
    main()
