#!/usr/bin/python3
"""u_theta(theta) with the fitted separation model and potential flow; p(theta) beside the
potential-flow pressure. Usage: SURFACE.csv SURFACE.json OUT.png"""
import json
import sys
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

d = np.genfromtxt(sys.argv[1], delimiter=",", names=True)
info = json.load(open(sys.argv[2]))
t0, A = np.radians(info["theta0_deg"]), info["amplitude"]
th = np.radians(d["theta_deg"])
model = np.where(th >= t0, -A * np.sin(th), -A * np.sin(t0) * th / t0)
fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
ax[0].plot(d["theta_deg"], d["u_theta"], "o", label="measured (ring)")
ax[0].plot(d["theta_deg"], model, "-", label=f"fit: theta0 = {info['theta0_deg']:.1f} deg")
ax[0].plot(d["theta_deg"], d["potential_u_theta"], "--", label="potential flow")
ax[0].plot(d["theta_deg"], d["u_r"], "s", ms=3, label="u_r")
ax[0].set(xlabel="theta (deg, from the rear)", ylabel="velocity in the tracer frame", title="surface flow")
ax[0].legend()
p = d["pressure"]
shift = np.nanmean(p) - np.nanmean(d["potential_dp"])
ax[1].plot(d["theta_deg"], p, "o", label="contact pressure on the tracer")
ax[1].plot(d["theta_deg"], d["potential_dp"] + shift, "--", label="p_inf + (rho/2) V^2 (1 - 4 sin^2), p_inf matched")
ax[1].set(xlabel="theta (deg, from the rear)", ylabel="force per unit length", title="surface pressure")
ax[1].legend()
fig.tight_layout()
fig.savefig(sys.argv[3], dpi=110)
