"""Independent reference for `cbdo simulate`: the closed loop of MODEL.md
sections 4-6 assembled from a design file (MODEL.md section 8) with scipy,
integrated with scipy's Radau and the exact sparse Jacobian.

    python3 scipy_closed_loop.py DESIGN.json [--rtol 1e-8] [--atol 1e-10] [--method Radau]

Prints one JSON line: time, I_xr, I_xc, the final observer error, the
plant state at t_end and the solver's statistics; with --samples, the
plant state and the observer error (the 2-norm of all estimate errors) at
equally spaced times. Written from MODEL.md
directly (not from the Rust code) so that the two implementations check
each other; used by the scaling harness (`scaling simulate`) for the
side-by-side speed comparison. Needs numpy and scipy.
"""
import argparse
import json
import time

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp


def build(d):
    N, n = d["nodes"], d["n"]
    A = {(b["i"], b["j"]): np.array(b["value"], float) for b in d["A"]}
    B = [np.array(b, float) for b in d["B"]]
    C = [np.array(c, float) for c in d["C"]]
    K = {(b["i"], b["j"]): np.array(b["value"], float) for b in d["K"]}
    L = [np.array(x, float) for x in d["L"]]
    Pti = [np.array(x, float) for x in d["Pt_inv"]]
    g, M = float(d["coupling"]), float(d["saturation"])
    sets = [sorted(s) for s in d["cover"]]
    adj = [set() for _ in range(N)]
    for u, v in d["comm_edges"]:
        adj[u].add(v)
        adj[v].add(u)
    Nb = [sorted(j for (i, j) in A if i == k and j != k) for k in range(N)]
    P = [[p for p, s in enumerate(sets) if k in s] for k in range(N)]
    # layout: plant, then per set p, member l, target i
    off, pos = [], []
    o = n * N
    for s in sets:
        off.append(o)
        pos.append({v: a for a, v in enumerate(s)})
        o += n * len(s) ** 2
    dim = o

    def e(p, l, i):
        s = len(sets[p])
        return off[p] + (pos[p][l] * s + pos[p][i]) * n

    def fused(l, j):
        idx = [e(q, l, j) for q in P[l] if j in pos[q]]
        return idx

    rows, cols, vals = [], [], []

    def add(r0, c0, blk, w=1.0):
        blk = np.atleast_2d(blk) * w
        for a in range(blk.shape[0]):
            for b in range(blk.shape[1]):
                if blk[a, b] != 0.0:
                    rows.append(r0 + a)
                    cols.append(c0 + b)
                    vals.append(blk[a, b])

    for (i, j), blk in A.items():
        add(i * n, j * n, blk)
    # saturated control u_i = sum_j K_ij sat(xbar_ij): F picks xbar_ij, G applies B_i K_ij
    frows, fcols, fvals, grows, gcols, gvals = [], [], [], [], [], []
    nsat = 0
    for (i, j), k in sorted(K.items()):
        idx = fused(i, j)
        for c in range(n):
            for ee in idx:
                frows.append(nsat + c)
                fcols.append(ee + c)
                fvals.append(1.0 / len(idx))
        bk = B[i] @ k
        for a in range(n):
            for b in range(n):
                if bk[a, b] != 0:
                    grows.append(i * n + a)
                    gcols.append(nsat + b)
                    gvals.append(bk[a, b])
        nsat += n
    for p, s in enumerate(sets):
        for l in s:
            for i in s:
                r0 = e(p, l, i)
                add(r0, r0, A[(i, i)])
                for j in Nb[i]:
                    if i == l or any(j in pos[q] for q in P[l]):
                        idx = fused(l, j)
                        for ee in idx:
                            add(r0, ee, A[(i, j)], 1.0 / len(idx))
                for (ii, j), k in K.items():
                    if ii != i:
                        continue
                    idx = fused(l, j)
                    if not idx:
                        continue
                    for ee in idx:
                        add(r0, ee, B[i] @ k, 1.0 / len(idx))
                W = Pti[i] if l == i else np.eye(n)
                if l == i:
                    lc = L[i] @ C[i]
                    add(r0, i * n, lc)
                    add(r0, r0, -lc)
                for j in adj[l]:
                    if j in pos[p]:
                        add(r0, e(p, j, i), W, g)
                        add(r0, r0, W, -g)
    Mm = sp.csr_matrix((vals, (rows, cols)), shape=(dim, dim))
    F = sp.csr_matrix((fvals, (frows, fcols)), shape=(nsat, dim))
    G = sp.csr_matrix((gvals, (grows, gcols)), shape=(dim, nsat))
    x0 = np.array(d["x0"], float)
    xh = d["xhat0"]
    xh = np.full(n * N, float(xh)) if not isinstance(xh, list) else np.array(xh, float)
    z0 = np.zeros(dim)
    z0[: n * N] = x0
    for p, s in enumerate(sets):
        for l in s:
            for i in s:
                z0[e(p, l, i): e(p, l, i) + n] = xh[i * n:(i + 1) * n]
    Ac = sp.lil_matrix((n * N, n * N))
    for (i, j), blk in A.items():
        Ac[i * n:(i + 1) * n, j * n:(j + 1) * n] += blk
    for (i, j), k in K.items():
        Ac[i * n:(i + 1) * n, j * n:(j + 1) * n] += B[i] @ k
    return Mm, F, G, M, z0, x0, sp.csr_matrix(Ac), n * N, sets, off, pos, n


def write_operators(path, Mm, GF, sets, off, pos, n, nx):
    """The operators of z' = M z + G sat(F z) as this script assembles them:
    M and the product G F (the Jacobian's part inside the saturation) as
    sorted (row, column, value) triplets, and where each estimate
    x^_li^(p) starts in this script's layout (plant first, then per set p,
    member l, node i)."""
    def triplets(a):
        a = sp.coo_matrix(a.tocsr())
        return sorted([int(r), int(c), float(v)] for r, c, v in zip(a.row, a.col, a.data) if v != 0.0)
    layout = [[p, l, i, off[p] + (pos[p][l] * len(s) + pos[p][i]) * n]
              for p, s in enumerate(sets) for l in s for i in s]
    with open(path, "w") as f:
        json.dump({"generator": "bench-suite/python/scipy_closed_loop.py --operators",
                   "plant": nx, "n": n, "estimates": layout,
                   "M": triplets(Mm), "GF": triplets(GF)}, f)
        f.write("\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("design")
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--atol", type=float, default=1e-10)
    ap.add_argument("--samples", type=int, default=0,
                    help="also print the plant state at this many equally spaced times (dense output)")
    ap.add_argument("--method", default="Radau")
    ap.add_argument("--operators", metavar="OUT.json",
                    help="write the assembled operators M and G F (triplets) and the layout, and stop")
    a = ap.parse_args()
    d = json.load(open(a.design))
    t_build = time.perf_counter()
    Mm, F, G, M, z0, x0, Ac, nx, sets, off, pos, n = build(d)
    t_build = time.perf_counter() - t_build
    if a.operators:
        write_operators(a.operators, Mm, G @ F, sets, off, pos, n, nx)
        return
    T = float(d["t_end"])

    def f(t, z):
        return Mm @ z + G @ np.clip(F @ z, -M, M)

    def jac(t, z):
        w = F @ z
        D = sp.diags((np.abs(w) < M).astype(float))
        return (Mm + G @ D @ F).tocsc()

    t0 = time.perf_counter()
    sol = solve_ivp(f, (0, T), z0, method=a.method, jac=jac, rtol=a.rtol, atol=a.atol, dense_output=True)
    t_sim = time.perf_counter() - t0
    solc = solve_ivp(lambda t, x: Ac @ x, (0, T), x0, method=a.method, jac=Ac.tocsc(), rtol=a.rtol, atol=a.atol, dense_output=True)
    # I_x by Gauss-Legendre on the dense output, per step
    gx, gw = np.polynomial.legendre.leggauss(5)

    def ix(s, k):
        tot = 0.0
        for t0_, t1_ in zip(s.t[:-1], s.t[1:]):
            ts = 0.5 * (t0_ + t1_) + 0.5 * (t1_ - t0_) * gx
            y = s.sol(ts)[:k]
            tot += 0.5 * (t1_ - t0_) * np.sum(gw * np.sum(y * y, axis=0))
        return tot

    def observer_error(z):
        err = 0.0
        for p, s in enumerate(sets):
            for l in s:
                for i in s:
                    ee = off[p] + (pos[p][l] * len(s) + pos[p][i]) * n
                    err += np.sum((z[ee:ee + n] - z[i * n:(i + 1) * n]) ** 2)
        return float(np.sqrt(err))

    zT = sol.y[:, -1]
    ts = np.linspace(0, T, a.samples) if a.samples > 0 else None
    zs = sol.sol(ts) if a.samples > 0 else None
    print(json.dumps({
        "method": a.method, "rtol": a.rtol, "atol": a.atol, "states": int(len(z0)),
        "status": sol.status, "build_s": t_build, "simulate_s": t_sim,
        "I_xr": ix(sol, nx), "I_xc": ix(solc, nx), "observer_error_final": observer_error(zT),
        "x_end": zT[:nx].tolist(), "nfev": int(sol.nfev), "njev": int(sol.njev), "nlu": int(sol.nlu),
        "steps": int(len(sol.t) - 1),
        **({"samples": zs[:nx].T.tolist(),
            "observer_error": [observer_error(zs[:, k]) for k in range(a.samples)]}
           if a.samples > 0 else {}),
    }))


if __name__ == "__main__":
    main()
