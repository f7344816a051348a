#!/usr/bin/python3
"""Table (Markdown) and plots (PNG) from work_precision's CSV. Usage: CSV OUT_PREFIX"""
import sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

rows = [line.strip().split(",") for line in open(sys.argv[1]) if "," in line]
prefix = sys.argv[2]
coll = [(float(r[1]), float(r[2]), float(r[3])) for r in rows if r[0] == "collision"]
energy = [(float(r[1]), float(r[2]), float(r[3]), int(r[4])) for r in rows if r[0] == "energy"]
steady = [(float(r[1]), int(r[4]), float(r[5]), float(r[6]), float(r[7])) for r in rows if r[0] == "steady"]
length = [r for r in rows if r[0] == "length"]
window = [(float(r[2]), float(r[3]), float(r[4])) for r in rows if r[0] == "window"]
box = [(float(r[2]), float(r[3]), int(r[4]), float(r[5]), float(r[6]), float(r[7])) for r in rows if r[0] in ("box", "length")]

# Cost per tau of the full 15k-body scene at the measured ~20 ns per particle-step (one thread,
# tests/bench/results: the AVX2 pair loop).
full_cost = lambda dt: 20e-9 * 15100 / dt

md = ["# Work against precision", "",
      "Costs: `s/tau here` is this process's wall time per tau; `s/tau full scene` scales 20 ns per",
      "particle-step (one thread) to the 15,100-body 210 x 105 scene.", "",
      "## Binary collision (small-small, eta_n = 0.75)", "",
      "| dt | restitution rel. error | contact-time rel. error | s/tau full scene |", "|---|---|---|---|"]
md += [f"| {dt:g} | {e:.2e} | {t:.2e} | {full_cost(dt):.3f} |" for dt, e, t in coll]
md += ["", "## Elastic frictionless packing (eta = 0, zeta = 0), 100 tau", "",
       "| dt | max relative energy error | s/tau here | bodies |", "|---|---|---|---|"]
md += [f"| {dt:g} | {e:.2e} | {c:.4f} | {n} |" for dt, e, c, n in energy]
if steady:
    ref = min(steady)[2]
    md += ["", "## Steady tracer speed, phi = 0.76, frictional, walls, F_ex = 0.5, 60 x 40, 300 tau (mean of the last 150)", "",
           f"Reference: dt = {min(steady)[0]:g}, V = {ref:.5f}.", "",
           "| dt | V | block error | V - V_ref | s/tau here |", "|---|---|---|---|---|"]
    md += [f"| {dt:g} | {v:.5f} | {err:.5f} | {v - ref:+.5f} | {c:.3f} |" for dt, n, v, err, c in steady]
if window:
    md += ["", "## Statistical error of V against averaging window (60 x 40, dt = 0.002)", "",
           "| window (tau) | V | block error | relative |", "|---|---|---|---|"]
    md += [f"| {w:g} | {v:.5f} | {e:.5f} | {e / v:.2%} |" for w, v, e in window]
if box:
    md += ["", "## Box size (dt = 0.002, mean over the second half)", "",
           "| box | bodies | V | block error | relative | s/tau here |", "|---|---|---|---|---|---|"]
    md += [f"| {lx:g} x {ly:g} | {n} | {v:.5f} | {e:.5f} | {e / v:.2%} | {c:.3f} |" for lx, ly, n, v, e, c in box]
open(prefix + ".md", "w").write("\n".join(md) + "\n")

fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
ax[0].loglog([c[0] for c in coll], [c[1] for c in coll], "o-", label="restitution")
ax[0].loglog([c[0] for c in coll], [c[2] for c in coll], "s-", label="contact time")
ax[0].set(xlabel="dt (tau)", ylabel="relative error", title="binary collision")
ax[0].legend()
ax[1].loglog([e[0] for e in energy], [e[1] for e in energy], "o-", label="measured")
ax[1].loglog([e[0] for e in energy], [energy[0][1] * (e[0] / energy[0][0]) ** 2 for e in energy], "k--", label="dt^2")
ax[1].set(xlabel="dt (tau)", ylabel="max |E - E0| / E0 over 100 tau", title="elastic packing")
ax[1].legend()
if steady:
    ax[2].errorbar([s[0] for s in steady], [s[2] for s in steady], yerr=[s[3] for s in steady], fmt="o-")
    ax[2].set_xscale("log")
    ax[2].set(xlabel="dt (tau)", ylabel="steady V", title="tracer speed, phi 0.76, F_ex 0.5")
fig.tight_layout()
fig.savefig(prefix + ".png", dpi=110)
print("written:", prefix + ".md", prefix + ".png")
