#!/usr/bin/python3
"""Writes REPRODUCTION.md from a finished reduced (or full) set: each number beside the paper's.
Usage: make_reproduction.py RUNS_DIR FIGURES_DIR OUT.md"""
import glob
import json
import os
import sys
import numpy as np
import sweep_results

runs, fig, out = sys.argv[1:4]

def table(name):
    return sweep_results.table(runs, name)

def summary(name, d):
    p = os.path.join(runs, name, d, "summary.json")
    return json.load(open(p)) if os.path.exists(p) else None

def num(x):
    try:
        v = float(x)
        return v if np.isfinite(v) else None
    except (TypeError, ValueError):
        return None

def run_tau(name):
    """Steps and tau (dt = 0.002, MODEL.md) of a set's runs, from its table."""
    steps = sorted({int(r["steps"]) for r in table(name)})
    return ", ".join(f"{s * 0.002:.0f} tau ({s:,} steps)" for s in steps) or "no runs"

def seed_text(name):
    seeds = sorted({int(r["seed"]) for r in table(name)})
    return f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}" if seeds else "no runs"


def beta_bounds(densities):
    """alpha = C (phi_c - phi)^-beta with phi_c held fixed: a weighted straight line of ln alpha
    against -ln(phi_c - phi), weights from each density's bootstrap error (independent
    resamples per density), so beta's error is the slope's. Also the model-free ratio of
    alpha at the two ends of the top of the range, and the beta each phi_c would need."""
    good = [d for d in densities if d.get("ok") and num(d.get("alpha")) and num(d.get("alpha_err"))]
    if len(good) < 3:
        return []
    phi = np.array([d["phi"] for d in good])
    a = np.array([d["alpha"] for d in good])
    sa = np.array([d["alpha_err"] for d in good])
    out = ["alpha = C (phi_c - phi)^-beta with phi_c held fixed (weighted fit of ln alpha over the "
           f"{len(good)} densities; sigma widened by sqrt(chi^2 / dof) where that exceeds 1; the 2-sigma "
           "bound is beta + 2 sigma):", "",
           "| phi_c held at | beta | excluded at 2 sigma | chi^2 / dof |", "|---|---|---|---|"]
    for pc in (0.8437, 0.840, 0.845, 0.850):
        if not np.all(pc > phi):
            continue
        x = -np.log(pc - phi)
        y = np.log(a)
        w = (a / sa) ** 2
        X = np.vstack([np.ones_like(x), x]).T
        cov = np.linalg.inv(X.T @ (X * w[:, None]))
        coef = cov @ (X.T @ (w * y))
        chi2 = float(np.sum(w * (y - X @ coef) ** 2))
        # A poor fit (chi^2 / dof above 1) widens the error by sqrt(chi^2 / dof).
        b, sb = coef[1], np.sqrt(cov[1, 1] * max(1.0, chi2 / (len(good) - 2)))
        out.append(f"| {pc:.4f} | {b:.3f} +- {sb:.3f} | beta > {b + 2 * sb:.3f} | {chi2 / (len(good) - 2):.1f} |")
    hi = good[-1]
    lo = min(good, key=lambda d: abs(d["phi"] - 0.82))
    if hi is not lo:
        r = hi["alpha"] / lo["alpha"]
        sr = r * np.hypot(hi["alpha_err"] / hi["alpha"], lo["alpha_err"] / lo["alpha"])
        paper = ((0.8437 - lo["phi"]) / (0.8437 - hi["phi"])) ** 0.277
        out += ["", f"alpha({hi['phi']:.3f}) / alpha({lo['phi']:.3f}) = {r:.3f} +- {sr:.3f}; the paper's phi_c = 0.8437 "
                f"and beta = 0.277 would make it {paper:.3f} ({(paper - r) / sr:.1f} sigma away)."]
    return out + [""]

lines = ["# The paper, reproduced (reduced set)", "",
         "Made by `tools/reproduce.sh` (then `tools/make_reproduction.py`): the full 210 x 105 box with",
         "walls, MODEL.md's defaults (eta_n = 0.75, zeta = 447, dt = 0.002); runs of",
         f"{run_tau('drag_mu0')} at mu = 0 ({seed_text('drag_mu0')}) and {run_tau('yield')} near jamming",
         f"({seed_text('yield')}). Error bars are block errors of one run, bootstraps over time blocks, or",
         "bootstraps over the runs of a density; the paper averaged 10 seeds.",
         "Figures are in `docs/reproduction/`. The tables are written by the script; the discussion",
         "after them is `docs/reproduction/discussion.md`, written by hand from these numbers.", ""]

# Separation angle
lines += ["## Separation angle (Fig. 3)", "", "| grains | runs | theta0 (deg), mean +- spread | paper |", "|---|---|---|---|"]
fits = sweep_results.surface_fits(fig)
for frictional, label, paper in ((False, "frictionless", "about 80"), (True, "frictional", "about 70")):
    th = [f["theta0"] for f in fits if f["frictional"] == frictional]
    if th:
        lines.append(f"| {label} | {len(th)} | {np.mean(th):.1f} +- {np.std(th):.1f} | {paper} |")
lines.append("")
# Every run's angle (also as FIGURES/theta0.csv), by friction and then by speed.
per_run = sorted(fits, key=lambda f: (f["frictional"], f["V"]))
if per_run:
    with open(os.path.join(fig, "theta0.csv"), "w") as csv:
        csv.write("run,V,theta0_deg,theta0_stderr_deg,amplitude_over_V,from_step,to_step\n")
        for f in per_run:
            amp = f["amplitude_over_V"]
            csv.write(f"{f['run']},{f['V']:.4f},{f['theta0']:.1f},{f['err']:.1f},{amp if amp is None else round(amp, 3)},"
                      f"{f['window'][0]},{f['window'][1]}\n")
    lines += [f"Every run (the paper's form, u_theta = -A sin theta above theta0 and 0 below, fitted to the "
              f"ring's binned flow over steps {per_run[0]['window'][0]} to {per_run[0]['window'][1]}; error: bootstrap "
              "over ten time blocks; A / V: the fitted amplitude over the tracer's speed):", "",
              "| run | V | theta0 (deg) | A / V |", "|---|---|---|---|"]
    for f in per_run:
        amp = f["amplitude_over_V"]
        lines.append(f"| {f['run']} | {f['V']:.4f} | {f['theta0']:.1f} +- {f['err']:.1f} | "
                     f"{'n/a' if amp is None else f'{amp:.3f}'} |")
    lines.append("")

# Drag law at mu = 0
rows = table("drag_mu0")
lines += ["## Drag law at mu = 0 (Fig. 4): F*/phi = k V*^2 through the origin, V* < 0.3", "",
          "k from V_lab (the tracer's speed) and from V_rel (against the grains' centre of mass, which",
          "drifts while the bed is not steady).", "",
          "| grains | points | k from V_lab | k from V_rel | perfect fluid, e = 0.92, theta0 = 80 | with the effective e |",
          "|---|---|---|---|---|---|"]
for mu, label in (("0", "frictionless"), ("0.2", "frictional")):
    sel = [r for r in rows if r["friction"] == mu and num(r["V_mean"]) and num(r["V_mean"]) < 0.3]
    if not sel:
        continue
    def k_of(column):  # over the rows that have both numbers
        use = [r for r in sel if num(r[column]) is not None and num(r["F_drag_mean"]) is not None]
        if not use:
            return float("nan")
        v2 = np.array([num(r[column]) ** 2 for r in use])
        y = np.array([num(r["F_drag_mean"]) / float(r["phi"]) for r in use])
        return float(np.sum(v2 * y) / np.sum(v2 * v2))
    s = summary("drag_mu0", sel[0]["dir"])
    pf = s["perfect_fluid"] if s else {"F_over_phi_per_V2": float("nan"), "e_used": float("nan")}
    lines.append(f"| {label} | {len(sel)} | {k_of('V_mean'):.1f} | {k_of('V_rel_mean'):.1f} | 22.24 | "
                 f"{pf['F_over_phi_per_V2']:.1f} (e = {pf['e_used']:.2f}) |")
lines.append("")
flags = {}
for r in rows:
    s = summary("drag_mu0", r["dir"])
    if s:
        f = s["momentum_balance"]["flag"].split(":")[0]
        flags[f] = flags.get(f, 0) + 1
lines += [f"Momentum balance of these runs: " + ", ".join(f"{v} {k}" for k, v in flags.items()) +
          ". Runs flagged not steady were still accelerating at their end (MODEL.md: V still rises after 200 tau).", ""]

# Yield force near jamming
fitp = os.path.join(fig, "yield_fit.json")
lines += ["## Yield force near jamming (Figs. 5-6), mu = 1e-3, frictionless grains", ""]
if os.path.exists(fitp):
    f = json.load(open(fitp))
    lines += ["| phi | F0 | alpha |", "|---|---|---|"]
    for d in f["densities"]:
        good = d.get("ok") and d["F0"] is not None and d["alpha"] is not None
        F0 = f"{d['F0']:.3f} +- {d['F0_err'] or float('nan'):.3f}" if good else f"n/a ({d['points']} points in the V window)"
        al = f"{d['alpha']:.2f} +- {d['alpha_err'] or float('nan'):.2f}" if good else "n/a"
        lines.append(f"| {d['phi']:.4f} | {F0} | {al} |")
    c = f["critical"]
    lines.append("")
    if isinstance(c, dict):
        def pm(key, digits):  # the value and its bootstrap error, where the fit gave one
            err = num(c.get(key + "_err"))
            return f"{c[key]:.{digits}f}" + (f" +- {err:.{digits}f}" if err is not None else "")
        lines += ["| | this run | paper |", "|---|---|---|",
                  f"| phi_c | {pm('phi_c', 4)} | 0.8437 |", f"| beta | {pm('beta', 3)} | 0.277 +- 0.028 |",
                  f"| beta' | {pm('beta_prime', 3)} | 0.312 +- 0.027 |", ""]
    else:
        lines += [f"Joint fit: {c}", ""]
    lines += beta_bounds(f["densities"])
yrows = table("yield")
seeds = sorted({int(r["seed"]) for r in yrows})
if seeds:
    lines += [f"Seeds: {', '.join(map(str, seeds))}; errors are bootstraps over the runs of each density "
              "(200 resamples of its (force, seed) runs).", ""]


def plate_capacity(name, d):
    """mu g sum m of a run's bed (grains and tracer), from its resolved scenario and summary:
    N/2 small and N/2 large grains (MODEL.md), masses (d_i/d)^2, the tracer's (D/d)^2 unless set."""
    import tomllib
    sc = tomllib.load(open(os.path.join(runs, name, d, "scenario.toml"), "rb"))
    s = summary(name, d)
    g = sc["grains"]
    tracer = sc["tracer"]["mass"] or sc["tracer"]["diameter"] ** 2
    total = s["grains"] / 2 * (g["small_diameter"] ** 2 + g["large_diameter"] ** 2) + tracer
    return sc["plate"]["mu"] * sc["plate"]["g"] * total


# Where the yield force lives: at each density's lowest force, how the bed's x-force splits.
lowest = {}
for r in yrows:
    if summary("yield", r["dir"]) and (r["phi"] not in lowest or float(r["force"]) < lowest[r["phi"]]):
        lowest[r["phi"]] = float(r["force"])
if lowest:
    lines += ["### Where the yield force lives: the bed's x-forces at the lowest force", "",
              "Time means over each run's steady window, averaged over its seeds (summary.json's "
              "momentum_balance): F_ex on the tracer, the plate's friction and the walls' tangential forces "
              "on the whole bed, and what is left (the bed's acceleration). The plate can give at most "
              "mu g sum m.", "",
              "| phi | F_ex | seeds | plate | walls | residual | plate capacity mu g sum m |", "|---|---|---|---|---|---|---|"]
    for phi in sorted(lowest, key=float):
        sel = [r for r in yrows if r["phi"] == phi and float(r["force"]) == lowest[phi] and summary("yield", r["dir"])]
        mb = [summary("yield", r["dir"])["momentum_balance"] for r in sel]
        mean = lambda key: np.mean([m[key] for m in mb])
        lines.append(f"| {float(phi):.3f} | {lowest[phi]:g} | {len(sel)} | {mean('plate_friction_x'):.4f} | "
                     f"{mean('wall_tangential_x'):.4f} | {mean('residual_x'):.4f} | "
                     f"{plate_capacity('yield', sel[0]['dir']):.4f} |")
    lines.append("")

# The yield force measured directly (dragsim yield), beside the extrapolation.
yp = os.path.join(runs, "yield_probes", "yield.json")
if os.path.exists(yp):
    y = json.load(open(yp))
    extrapolated = {round(d["phi"], 4): d for d in (json.load(open(fitp))["densities"] if os.path.exists(fitp) else [])}
    lines += ["### The yield force measured directly", "",
              f"`dragsim yield` (`tools/reproduce.sh`): each density's flowing run at its lowest force and "
              f"lowest seed (the source column) branched at lower forces from its last state, bisected to "
              f"{y['options']['tolerance']:g}; stuck means {y['stuck_means']}.", "",
              "| phi | F0 direct | bracket [stuck, flowing] | probes | source | F0 extrapolated (V(F) to V = 0) |",
              "|---|---|---|---|---|---|"]
    for d in y["densities"]:
        e = extrapolated.get(round(d["phi"], 4))
        ext = f"{e['F0']:.3f} +- {e['F0_err'] or float('nan'):.3f}" if e and e.get("ok") and e["F0"] is not None else "n/a"
        if "F0_direct" in d:
            source = os.path.basename(os.path.normpath(d["source"]["run"]))
            # No stuck probe (the bracket starts at 0): F0 is below the lowest flowing force,
            # not the bracket's midpoint.
            direct = f"< {d['bracket'][1]:.4f}" if d["bracket"][0] == 0 else f"{d['F0_direct']:.4f}"
            lines.append(f"| {d['phi']:.4f} | {direct} | [{d['bracket'][0]:.4f}, {d['bracket'][1]:.4f}] | "
                         f"{len(d['probes'])} | {source} | {ext} |")
        else:
            lines.append(f"| {d['phi']:.4f} | {d['problem']} | | | | {ext} |")
    lines += ["", "Each probe: F_ex, then the tracer's speed through the bed over its last window, the probe's "
              "length in tau and its class (u: undecided).", "", "| phi | probes |", "|---|---|"]
    for d in y["densities"]:
        probes = sorted(d.get("probes", []), key=lambda p: -p["force"])
        lines.append(f"| {d['phi']:.4f} | " + "; ".join(
            f"{p['force']:.4f}: {p['window_speed']:.4f} ({p['tau']:.0f}, {p['class']}{', u' if p['undecided'] else ''})"
            for p in probes) + " |")
    lines.append("")
motion = {}
for r in yrows:
    s = summary("yield", r["dir"])
    if s:
        m = s["tracer"].get("motion", "unknown")
        motion[m] = motion.get(m, 0) + 1
lines += ["Runs by motion: " + ", ".join(f"{v} {k}" for k, v in motion.items()) + ".", ""]

# Checks
lines += ["## Checks", "", "| scene (phi 0.76, F_ex 0.35) | V | V error |", "|---|---|---|"]
for name, d, label in (("drag_mu0", "phi0.76_F0.35_mu0.2_seed1", "frictional grains, zeta = 447, frictional walls"),
                       ("check_rolling", "phi0.76_F0.35_mu0.2_seed1", "frictional grains, zeta = 0.894"),
                       ("check_walls", "phi0.76_F0.35_mu0.2_seed1", "frictional grains, frictionless walls"),
                       ("drag_mu0", "phi0.76_F0.35_mu0_seed1", "frictionless grains, frictional walls"),
                       ("check_walls", "phi0.76_F0.35_mu0_seed1", "frictionless grains, frictionless walls")):
    s = summary(name, d)
    if s:
        t = s["tracer"]
        lines.append(f"| {label} | {t['V_mean']:.4f} | {t['V_stderr'] or float('nan'):.4f} |")
lines += ["", "## Figures", ""]
for p in sorted(glob.glob(os.path.join(fig, "*.png"))):
    if "surface_" in os.path.basename(p) and "phi0.76_F0.35" not in p:
        continue
    lines.append(f"- `{os.path.basename(p)}`")
discussion = os.path.join(os.path.dirname(os.path.abspath(out)), "docs", "reproduction", "discussion.md")
if os.path.exists(discussion):
    lines += ["", open(discussion).read().rstrip()]
open(out, "w").write("\n".join(lines) + "\n")
print("written", out)
