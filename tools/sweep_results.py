"""What the paper's scripts (plot_drag_law.py, make_reproduction.py) read from a set of sweeps:
each sweep's results table and the separation angles of the surface analyses."""
import csv
import glob
import json
import os


def table(runs, name):
    """Rows of RUNS/NAME/results.csv (a sweep's table), or [] before the sweep has run."""
    path = os.path.join(runs, name, "results.csv")
    return list(csv.DictReader(open(path))) if os.path.exists(path) else []


def surface_fits(fig):
    """Every FIG/surface_*.json that has theta0, by name: dicts with run (the name after
    surface_), V, theta0, err (0 if none), frictional, amplitude_over_V (or None), window."""
    fits = []
    for path in sorted(glob.glob(os.path.join(fig, "surface_*.json"))):
        s = json.load(open(path))
        if s.get("theta0_deg") is None:
            continue
        name = os.path.basename(path)[len("surface_"):-len(".json")]
        fits.append({"run": name, "V": s["tracer_speed_mean"], "theta0": s["theta0_deg"],
                     "err": s.get("theta0_stderr_deg") or 0.0, "frictional": "mu0.2" in name,
                     "amplitude_over_V": s.get("amplitude_over_speed"), "window": tuple(s["window"])})
    return fits


def surface_angles(fig):
    """(V, theta0, its error or 0, frictional) of every FIG/surface_*.json that has theta0."""
    return [(f["V"], f["theta0"], f["err"], f["frictional"]) for f in surface_fits(fig)]


def runs_label(runs):
    """The runs of a figure by name (their folders' names, never a machine path)."""
    names = [os.path.basename(os.path.normpath(r)) for r in runs]
    return names[0] if len(names) == 1 else f"{len(names)} runs ({names[0]}, ...)"
