"""scipy's dense Lyapunov and Riccati solvers on the matrices of the
`scaling dense` harness (same closed-form entries, no RNG), for the
side-by-side comparison.

    python3 scipy_dense.py N [--care]

Prints one JSON line: the solve time (best of three, as the Rust side
takes its best of several) and the relative residual.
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


def main():
    n = int(sys.argv[1])
    care = "--care" in sys.argv
    m, b = matrices(n)
    q = np.eye(n)
    if care:
        a = m
        r = np.eye(b.shape[1])
        t = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            x = sl.solve_continuous_are(a, b, q, r)
            t = min(t, time.perf_counter() - t0)
        lin = a.T @ x + x @ a
        res = lin - x @ b @ np.linalg.solve(r, b.T) @ x + q
        rel = np.linalg.norm(res) / max(np.linalg.norm(q), np.linalg.norm(lin))
    else:
        a = m - 3.0 * np.eye(n)
        t = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            x = sl.solve_continuous_lyapunov(a.T, -q)
            t = min(t, time.perf_counter() - t0)
        rel = np.linalg.norm(a.T @ x + x @ a + q) / np.linalg.norm(q)
    print(json.dumps({"n": n, "care": care, "seconds": t, "residual": float(rel)}))


if __name__ == "__main__":
    main()
