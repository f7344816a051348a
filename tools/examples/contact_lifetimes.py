#!/usr/bin/python3
"""The contact-lifetime histogram of a run from its event stream, with the dragsim module.

    PYTHONPATH=build/python tools/examples/contact_lifetimes.py RUN_DIR [--out lifetimes.png]

Each contact begin is paired with the next end of the same pair; contacts still open at the
stream's end have no lifetime (only a lower bound) and are counted apart, as are those open at
the run's first step (their true begin is earlier). Lifetimes are split by pair type
(grain-grain, grain-tracer, grain-wall, tracer-wall) and drawn as log-binned probability
densities. (`dragsim events` makes the same table in C++, with each contact's position
relative to the tracer; this example shows the raw events from Python.)
"""
import argparse

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import dragsim


def lifetimes(ev):
    """(first, second, begin, end) of every complete contact; and how many are still open."""
    begins = {}
    rows = []
    changes = [(int(s), 0, int(i), int(j)) for s, i, j in ev.contact_end] + \
              [(int(s), 1, int(i), int(j)) for s, i, j in ev.contact_begin]
    changes.sort()  # at one step, ends come before begins (a pair never ends and begins in one step)
    for step, is_begin, i, j in changes:
        if is_begin:
            begins[(i, j)] = step
        elif (i, j) in begins:
            rows.append((i, j, begins.pop((i, j)), step))
    return np.array(rows, dtype=np.int64).reshape(-1, 4), len(begins)


def pair_type(first, second, has_tracer):
    """As `dragsim events` names them: the tracer is body 0, the walls have the two top ids."""
    wall = (second >= dragsim.BOTTOM_WALL_ID) | (first >= dragsim.BOTTOM_WALL_ID)
    tracer = has_tracer & ((first == 0) | (second == 0))
    return np.where(wall, np.where(tracer, "tracer-wall", "grain-wall"),
                    np.where(tracer, "grain-tracer", "grain-grain"))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--out", default="contact_lifetimes.png")
    a = p.parse_args()
    r = dragsim.Run(a.run)
    dt = r.scenario["run"]["dt"]
    ev = r.events()
    rows, still_open = lifetimes(ev)
    first_step = int(min(ev.contact_begin["step"].min(), ev.tracer["step"].min())) if len(ev.contact_begin) else 0
    complete = rows[rows[:, 2] > first_step]  # those open at the first step began earlier: censored
    tau = (complete[:, 3] - complete[:, 2]) * dt
    has_tracer = r.scenario["tracer"]["diameter"] > 0
    types = pair_type(complete[:, 0].astype(np.uint64), complete[:, 1].astype(np.uint64), has_tracer)
    print(f"{len(ev.contact_begin)} begins, {len(ev.contact_end)} ends: {len(complete)} complete lifetimes, "
          f"{still_open} still open, {len(rows) - len(complete)} open at the first step")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    if len(tau):
        bins = np.logspace(np.log10(max(tau.min(), dt)), np.log10(tau.max()) + 1e-9, 30)
        for kind in ("grain-grain", "grain-tracer", "grain-wall", "tracer-wall"):
            t = tau[types == kind]
            if len(t) == 0:
                continue
            print(f"  {kind}: {len(t)} lifetimes, median {np.median(t):.4g} tau, mean {t.mean():.4g} tau")
            density, edges = np.histogram(t, bins=bins, density=True)
            centres = np.sqrt(edges[1:] * edges[:-1])
            ax.loglog(centres[density > 0], density[density > 0], "o-", ms=3, label=f"{kind} ({len(t)})")
    ax.set_xlabel("contact lifetime / tau")
    ax.set_ylabel("probability density")
    ax.set_title(f"contact lifetimes, steps {first_step}..{r.target_step}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"written {a.out}")


if __name__ == "__main__":
    main()
