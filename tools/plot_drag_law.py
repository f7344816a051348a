#!/usr/bin/python3
"""The paper's drag-law figures from a reduced (or full) set of sweeps.
Usage: plot_drag_law.py RUNS_DIR FIGURES_DIR
  Fig. 4: F_drag/phi against V^2 (mu = 0), with the perfect-fluid lines (e = 0.92, theta0 = 80
          degrees: 22.24 V^2; and each run's own effective e and the paper's theta0);
  Fig. 6: F_drag against V^2 per density (mu = 1e-3) with the fits, and alpha, F0 against
          phi_c - phi with the fitted power laws;
  theta0 against V from the surface analyses."""
import json
import os
import sys
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import sweep_results

runs, fig = sys.argv[1], sys.argv[2]

def table(name):
    return sweep_results.table(runs, name)

# Fig. 4
rows = table("drag_mu0")
f, ax = plt.subplots(figsize=(6, 4.5))
for mu, marker in (("0", "o"), ("0.2", "s")):
    sel = [r for r in rows if r["friction"] == mu and r["V_mean"] not in ("", "nan")]
    v = np.array([float(r["V_mean"]) for r in sel])
    fd = np.array([float(r["F_drag_mean"]) / float(r["phi"]) for r in sel])
    ax.plot(v ** 2, fd, marker, label=f"grains mu_s = {mu}")
if rows:
    vmax = max(float(r["V_mean"]) for r in rows if r["V_mean"] not in ("", "nan"))
    x = np.linspace(0, vmax ** 2, 50)
    ax.plot(x, 22.24 * x, "k--", label="perfect fluid, e = 0.92, theta0 = 80: 22.24 V^2")
    summaries = [json.load(open(os.path.join(runs, "drag_mu0", r["dir"], "summary.json"))) for r in rows[:1]]
    if summaries and "perfect_fluid" in summaries[0]:
        k = summaries[0]["perfect_fluid"]["F_over_phi_per_V2"]
        ax.plot(x, k * x, "k:", label=f"perfect fluid, effective e: {k:.1f} V^2")
seeds = sorted({int(r["seed"]) for r in rows})
ax.set(xlabel="V*^2", ylabel="F*/phi", title=f"drag law, mu = 0 (Fig. 4), seeds {', '.join(map(str, seeds))}, "
       "V from each run's steady window")
ax.legend(fontsize=8)
f.tight_layout()
f.savefig(os.path.join(fig, "fig4_drag_law.png"), dpi=110)

# Fig. 6
rows = table("yield")
fitfile = os.path.join(fig, "yield_fit.json")
fits = json.load(open(fitfile)) if os.path.exists(fitfile) else {}
f, ax = plt.subplots(1, 2, figsize=(12, 4.5))
colour = {}  # each density's points and fit line in one colour
for k, phi in enumerate(sorted({r["phi"] for r in rows}, key=float)):
    colour[float(phi)] = f"C{k}"
    sel = [r for r in rows if r["phi"] == phi and r["V_mean"] not in ("", "nan")]
    v = np.array([float(r["V_mean"]) for r in sel])
    ax[0].plot(v ** 2, [float(r["force"]) for r in sel], "o", color=colour[float(phi)], label=f"phi = {float(phi):.3f}")
for d in fits.get("densities", []):
    if d.get("ok") and d.get("alpha") is not None:
        x = np.linspace(0, 0.09, 20)
        near = min(colour, key=lambda p: abs(p - d["phi"])) if colour else None  # the sweep's nominal phi
        ax[0].plot(x, d["F0"] + d["alpha"] * x, "-", lw=0.8, color=colour.get(near, "k"))
seeds = sorted({int(r["seed"]) for r in rows})
steps = sorted({int(r["steps"]) for r in rows})
ax[0].set(xlabel="V*^2", ylabel="F_ex*", title=f"F = F0 + alpha V^2 (mu = 1e-3), seeds {', '.join(map(str, seeds))}, "
          f"{'/'.join(map(str, steps))} steps,\nV from each run's steady window")
ax[0].legend(fontsize=8)
crit = fits.get("critical")
if isinstance(crit, dict):
    dens = [d for d in fits["densities"] if d.get("ok")]
    gap = np.array([crit["phi_c"] - d["phi"] for d in dens])
    ax[1].loglog(gap, [d["alpha"] for d in dens], "o", label="alpha")
    ax[1].loglog(gap, [d["F0"] for d in dens], "s", label="F0")
    g = np.linspace(gap.min(), gap.max(), 20)
    ax[1].loglog(g, crit["C_alpha"] * g ** -crit["beta"], "-", label=f"beta = {crit['beta']:.3f}")
    ax[1].loglog(g, crit["C_F0"] * g ** -crit["beta_prime"], "--", label=f"beta' = {crit['beta_prime']:.3f}")
    ax[1].set(xlabel=f"phi_c - phi (phi_c = {crit['phi_c']:.4f})", title="near jamming (Fig. 6)")
    ax[1].legend(fontsize=8)
else:
    ax[1].text(0.5, 0.5, "no joint fit: it needs five densities\nwith F0 and alpha (see yield_fit.json)",
               ha="center", va="center", transform=ax[1].transAxes)
    ax[1].set_axis_off()
f.tight_layout()
f.savefig(os.path.join(fig, "fig6_yield.png"), dpi=110)

# theta0 against V
pts = sweep_results.surface_angles(fig)
f, ax = plt.subplots(figsize=(6, 4.5))
for frictional, marker, label in ((False, "o", "frictionless"), (True, "s", "frictional")):
    sel = [p for p in pts if p[3] == frictional]
    if sel:
        ax.errorbar([p[0] for p in sel], [p[1] for p in sel], yerr=[p[2] for p in sel], fmt=marker, label=label)
ax.axhline(80, ls="--", c="k", lw=0.8)
ax.axhline(70, ls=":", c="k", lw=0.8)
# The runs, seeds and windows the angles come from (every surface_*.json says its window).
windows = sorted({f["window"] for f in sweep_results.surface_fits(fig)})
drag_seeds = sorted({int(r["seed"]) for r in table("drag_mu0")})
ax.set(xlabel="V*", ylabel="theta0 (deg)",
       title=f"separation angle, paper-form fit: {len(pts)} drag_mu0 run{'s' * (len(pts) != 1)}, "
             f"seed{'s' * (len(drag_seeds) != 1)} {', '.join(map(str, drag_seeds))},\n"
             f"steps {', '.join(f'{a}..{b}' for a, b in windows)} (paper: 80 frictionless, 70 frictional)")
ax.legend()
f.tight_layout()
f.savefig(os.path.join(fig, "theta0_vs_V.png"), dpi=110)
print("written:", ", ".join(sorted(os.listdir(fig))))
