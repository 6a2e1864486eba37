"""Draws docs/distributed_period.svg from docs/data/distributed_sweep.txt
(the runs of distributed_sweep.sh): the observer error at 10 s and the gap
I_xr - I_xc against the sampling period, for theta = 2, 7, 15, emulation
(MODEL.md §9) against the sampled-data redesign (§9a), with the
continuous loop's gap as a dotted line.

    python3 docs/data/distributed_plots.py     # needs matplotlib
"""
import pathlib

import matplotlib

matplotlib.use("svg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
rows = [l.split() for l in (HERE / "distributed_sweep.txt").read_text().splitlines() if l.strip()]
fig, (ax_e, ax_g) = plt.subplots(1, 2, figsize=(11, 4.2))
colours = {"2": "tab:red", "7": "tab:orange", "15": "tab:blue"}
for th, c in colours.items():
    cont = [float(r[4]) for r in rows if r[0] == th and r[1] == "continuous"][0]
    for obs, style, name in (("emulation", "--", "emulation"), ("discrete", "-", "redesign")):
        pts = [(float(r[2][2:]), float(r[4]), float(r[5])) for r in rows
               if r[0] == th and r[1] == obs and r[2].startswith("h=")]
        h = [p[0] for p in pts]
        ax_e.loglog(h, [max(p[2], 1e-18) for p in pts], style, color=c, marker="o", ms=3,
                    label=f"θ = {th}, {name}")
        ax_g.loglog(h, [p[1] for p in pts], style, color=c, marker="o", ms=3,
                    label=f"θ = {th}, {name}")
    ax_g.axhline(cont, color=c, ls=":", lw=1)
ax_e.set_title("observer error at t = 10 s")
ax_g.set_title("I_xr − I_xc (dotted: the continuous loop)")
for ax in (ax_e, ax_g):
    ax.set_xlabel("sampling period h [s]")
    ax.grid(True, which="major", alpha=0.3)
ax_e.set_ylabel("error norm")
ax_g.set_ylabel("gap")
ax_e.legend(fontsize=7, loc="upper left")
fig.suptitle("Paper's example, 47 agents: emulation (dashed) against the sampled-data redesign (solid)")
fig.tight_layout()
fig.savefig(HERE.parent / "distributed_period.svg", metadata={"Date": None})
