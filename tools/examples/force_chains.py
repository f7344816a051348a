#!/usr/bin/python3
"""The force-chain picture of the paper's Fig. 5b from a run, with the dragsim module.

    PYTHONPATH=build/python tools/examples/force_chains.py RUN_DIR [--step K] [--out chains.png]

Replays the run to step K (default: its last step), draws every grain as a grey disk, the
tracer in red, and every touching pair as a line between the centres, its width and darkness
growing with |f_n| / <|f_n|>. Prints the network's statistics.
"""
import argparse

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.patches import Circle
import numpy as np

import dragsim


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--step", type=int, help="default: the run's last step")
    p.add_argument("--out", default="force_chains.png")
    a = p.parse_args()
    r = dragsim.Run(a.run)
    step = a.step if a.step is not None else r.target_step
    c = r.chains(step)
    st = c.statistics
    print(f"step {c.step}: {st['contacts']} contacts, coordination {st['coordination']:.3f} "
          f"({st['coordination_without_rattlers']:.3f} without rattlers, {100 * st['rattler_fraction']:.1f}% rattlers), "
          f"<|f_n|> = {st['mean_normal_force']:.4g}")

    lx, ly = c.box
    fig, ax = plt.subplots(figsize=(12, 12 * ly / lx + 0.6))
    grains = [Circle((x, y), rad) for x, y, rad in zip(c.x, c.y, c.radius)]
    disks = PatchCollection(grains, facecolor="0.88", edgecolor="0.75", linewidth=0.2)
    ax.add_collection(disks)
    if c.has_tracer:
        ax.add_patch(Circle((c.x[0], c.y[0]), c.radius[0], facecolor="tab:red", edgecolor="darkred", zorder=3))
    f = np.abs(c.pairs["normal_force"]) / max(st["mean_normal_force"], 1e-300)
    seg = c.segments
    # A pair across the periodic edge is drawn from the first body to the second's image.
    strong = f > 0.2  # the weak network is left out, as in the paper's picture
    lines = LineCollection(seg[strong], linewidths=0.4 + 1.2 * np.minimum(f[strong], 4.0),
                           colors=plt.cm.Greys(0.35 + 0.65 * np.minimum(f[strong], 4.0) / 4.0), zorder=2)
    ax.add_collection(lines)
    ax.set_xlim(0, lx)
    ax.set_ylim(0, ly)
    ax.set_aspect("equal")
    ax.set_title(f"force chains at step {c.step} (t = {c.time:g} tau), line width ~ |f_n|/<|f_n|>")
    ax.set_xlabel("x / d")
    ax.set_ylabel("y / d")
    fig.tight_layout()
    fig.savefig(a.out, dpi=150)
    print(f"written {a.out}")


if __name__ == "__main__":
    main()
