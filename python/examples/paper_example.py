"""The paper's example from Python: 47 microgrids, the paper's cover, the
high-gain observers at theta = 15, 7 and 2 against the centralized law, and
the paper's three figures (matplotlib, optional).

    python examples/paper_example.py [--out DIR] [--samples K]

The networks are ``cbdo demo``'s (seed 1): a grid-like physical network of
47 nodes and a communication network with S_pc = 0.845. Writes
DIR/trajectories.png (x_c alone, then x_r at theta = 15, 7, 2),
DIR/convergence.png (|x_r| and |x_r - x_c| on a log scale) and
DIR/dimensions.png (observer dimension per agent: traditional, before and
after merging), and prints the numbers they show.
"""

import argparse
import os

import numpy as np

import cbdo

THETAS = (15.0, 7.0, 2.0)


def dimensions(phys, comm, n=2):
    """max / mean / min observer dimension per agent for the traditional
    observer, the paper's cover before merging and after."""
    before = cbdo.cover(phys, comm, phase1_only=True, n=n)["stats"]
    after = cbdo.cover(phys, comm, n=n)["stats"]
    trad = after["traditional_dim"]
    return {
        "traditional": (trad, trad, trad),
        "before merging": (before["max_dim"], before["mean_dim"], before["min_dim"]),
        "after merging": (after["max_dim"], after["mean_dim"], after["min_dim"]),
    }


def run(samples):
    phys, comm = cbdo.generate(47, similarity=0.85, seed=1, comm_seed=8)
    runs = {}
    for theta in THETAS:
        d = cbdo.design(phys, comm, theta=theta)
        runs[theta] = cbdo.simulate(d, samples=samples)
    return phys, comm, runs


def report(dims, runs):
    print("observer dimension per agent (max / mean / min):")
    for k, (mx, mean, mn) in dims.items():
        print(f"  {k:15s} {mx:4d} / {mean:7.2f} / {mn:3d}")
    print("theta   status     I_xr          I_xc          max|x_r - x_c|  |x_r(t_end)|")
    for theta, r in runs.items():
        gap = np.max(np.abs(r["x"] - r["x_c"]))
        print(f"{theta:5g}   {r['status']:9s}  {r['I_xr']:.6e}  {r['I_xc']:.6e}  "
              f"{gap:.3e}       {np.linalg.norm(r['x'][-1]):.3e}")


def draw(out, dims, runs):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out, exist_ok=True)
    first = next(iter(runs.values()))
    t = first["t"]
    # x_c alone, then x_r at each theta: the frequency deviation (the first
    # component) of every node
    fig, axes = plt.subplots(1, 1 + len(runs), figsize=(16, 3.6), sharey=True)
    panels = [("centralized $x_c$", first["x_c"])]
    panels += [(rf"distributed $x_r$, $\theta$ = {th:g}", r["x"]) for th, r in runs.items()]
    for ax, (title, x) in zip(axes, panels):
        ax.plot(t, x[:, 0::2], lw=0.7)
        ax.set_title(title)
        ax.set_xlabel("time t [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("frequency deviation $x_{i,1}$")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "trajectories.png"), dpi=120)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8))
    a1.semilogy(t, np.linalg.norm(first["x_c"], axis=1), "k", label="centralized $x_c$")
    for th, r in runs.items():
        a1.semilogy(r["t"], np.linalg.norm(r["x"], axis=1), "--", label=rf"$\theta$ = {th:g}")
        # from the first sample on: at t = 0 both start at x(0)
        a2.semilogy(r["t"][1:], np.linalg.norm(r["x"] - r["x_c"], axis=1)[1:], label=rf"$\theta$ = {th:g}")
    a1.set_title("$|x_r(t)|$")
    a2.set_title("$|x_r(t) - x_c(t)|$")
    for a in (a1, a2):
        a.set_xlabel("time t [s]")
        a.grid(alpha=0.3, which="both")
        a.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "convergence.png"), dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    labels = ["max", "mean", "min"]
    width = 0.26
    for k, (name, vals) in enumerate(dims.items()):
        xs = np.arange(3) + (k - 1) * width
        bars = ax.bar(xs, vals, width, label=name)
        ax.bar_label(bars, fmt="%.4g", fontsize=8)
    ax.set_xticks(np.arange(3), labels)
    ax.set_ylabel("observer dimension per agent")
    ax.set_title("47 nodes, n = 2")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "dimensions.png"), dpi=120)
    plt.close(fig)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="paper_figures")
    p.add_argument("--samples", type=int, default=1001)
    a = p.parse_args()
    phys, comm, runs = run(a.samples)
    dims = dimensions(phys, comm)
    report(dims, runs)
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("figures need matplotlib: pip install matplotlib")
        return
    draw(a.out, dims, runs)
    print(f"wrote {a.out}/trajectories.png, convergence.png, dimensions.png")


if __name__ == "__main__":
    main()
