#!/usr/bin/python3
"""Force-chain picture: each contact a segment, line width proportional to |f_n|.
Usage: plot_chains.py CHAINS.csv OUT.png BOX_X BOX_Y"""
import os
import sys
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.collections import LineCollection

csv, png, lx, ly = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
# RUN/chains/step_K.csv: the title names the run and the step, never a machine path.
run = os.path.basename(os.path.dirname(os.path.dirname(os.path.abspath(csv))))
step = os.path.splitext(os.path.basename(csv))[0].replace("step_", "")
d = np.genfromtxt(csv, delimiter=",", names=True)
f = np.abs(np.atleast_1d(d["normal_force"]))
segments = np.stack([np.column_stack([d["x1"], d["y1"]]), np.column_stack([d["x2"], d["y2"]])], axis=1)
width = 3.0 * f / f.max() if f.size and f.max() > 0 else f
fig, ax = plt.subplots(figsize=(12, 12 * ly / lx))
ax.add_collection(LineCollection(segments, linewidths=width, colors="black"))
ax.set(xlim=(0, lx), ylim=(0, ly), aspect="equal", title=f"force chains: run {run}, step {step}  (line width ~ |f_n|)")
fig.tight_layout()
fig.savefig(png, dpi=100)
