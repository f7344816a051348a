#!/usr/bin/python3
"""Density map with streamlines of the measured flow in the tracer's frame, beside the
perfect-fluid streamlines psi = V (r - a^2/r) sin(theta). Usage: FIELDS.h5 FIELDS.json OUT.png"""
import json
import os
import sys
import h5py
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sweep_results import runs_label

h5, meta, png = sys.argv[1:4]
info = json.load(open(meta))
with h5py.File(h5, "r") as f:
    phi = f["area_fraction"][:]
    ux = f["velocity_x"][:]
    uy = f["velocity_y"][:]
w, b = info["half_width"], info["bin"]
c = np.arange(-w + b / 2, w, b)
X, Y = np.meshgrid(c, c)
a = info["tracer_diameter"] / 2
fig, ax = plt.subplots(figsize=(8, 7))
im = ax.pcolormesh(X, Y, phi, shading="auto", cmap="viridis")
fig.colorbar(im, ax=ax, label="area fraction")
ax.streamplot(c, c, np.nan_to_num(ux), np.nan_to_num(uy), color="white", density=1.2, linewidth=0.7)
# Potential flow past the tracer in its frame: the far field moves at +V along x.
V = max(info["tracer_speed_at_end"], 1e-12)
R, T = np.hypot(X, Y), np.arctan2(Y, X)
psi = V * (R - a * a / np.maximum(R, 1e-9)) * np.sin(T)
psi[R < a] = np.nan
ax.contour(X, Y, psi, levels=15, colors="red", linewidths=0.6)
ax.add_patch(plt.Circle((0, 0), a, color="grey"))
ax.set(aspect="equal", xlabel="x - X (d)", ylabel="y - Y (d)",
       title=f"{runs_label(info['runs'])}, steps {info['window'][0]}..{info['window'][1]} every {info['every']}\n"
             "measured flow (white), potential flow (red)")
fig.tight_layout()
fig.savefig(png, dpi=110)
