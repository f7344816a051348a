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


def surface_angles(fig):
    """(V, theta0, its error or 0, frictional) of every FIG/surface_*.json that has theta0."""
    points = []
    for path in glob.glob(os.path.join(fig, "surface_*.json")):
        s = json.load(open(path))
        if s.get("theta0_deg") is not None:
            points.append((s["tracer_speed_mean"], s["theta0_deg"], s.get("theta0_stderr_deg") or 0.0,
                           "mu0.2" in os.path.basename(path)))
    return points


def runs_label(runs):
    """The runs of a figure by name (their folders' names, never a machine path)."""
    names = [os.path.basename(os.path.normpath(r)) for r in runs]
    return names[0] if len(names) == 1 else f"{len(names)} runs ({names[0]}, ...)"
