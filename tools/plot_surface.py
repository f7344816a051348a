#!/usr/bin/python3
"""u_theta(theta) with the fitted separation model (the paper's form) and potential flow;
p(theta) beside the perfect-fluid pressure p_inf + (rho/2) V^2 (1 - 4 sin^2 theta) with
p_inf = (1 + e) rho V^2, no free parameter: the run's e and the paper's 0.92.
Usage: SURFACE.csv SURFACE.json OUT.png"""
import json
import os
import sys
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sweep_results import runs_label

d = np.genfromtxt(sys.argv[1], delimiter=",", names=True)
info = json.load(open(sys.argv[2]))
t0, A = np.radians(info["theta0_deg"]), info["amplitude"]
th = np.radians(d["theta_deg"])
model = np.where(th >= t0, -A * np.sin(th), 0.0)  # attached above theta0, no flow in the wake
err = info.get("theta0_stderr_deg")
err_text = f" +- {err:.1f}" if err is not None else ""
fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
ax[0].plot(d["theta_deg"], d["u_theta"], "o", label="measured (ring)")
ax[0].plot(d["theta_deg"], model, "-", label=f"fit: theta0 = {info['theta0_deg']:.1f}{err_text} deg")
ax[0].plot(d["theta_deg"], d["potential_u_theta"], "--", label="potential flow")
ax[0].plot(d["theta_deg"], d["u_r"], "s", ms=3, label="u_r")
ax[0].set(xlabel="theta (deg, from the rear)", ylabel="velocity in the tracer frame", title="surface flow")
ax[0].legend()
pf = info["perfect_fluid_pressure"]
ax[1].plot(d["theta_deg"], d["pressure"], "o", label="contact pressure on the tracer")
ax[1].plot(d["theta_deg"], d["potential_p"], "--", label=f"perfect fluid, e = {pf['e']:.2f} (the run's)")
ax[1].plot(d["theta_deg"], d["potential_p_paper_e"], ":", label=f"perfect fluid, e = {pf['e_paper']} (the paper's)")
drag = info["drag"]
ax[1].set(xlabel="theta (deg, from the rear)", ylabel="force per unit length",
          title=f"surface pressure: drag from p {drag['from_normal_pressure']:.3g}, "
                f"measured {drag['measured_contact_force']:.3g}")
ax[1].legend()
fig.suptitle(f"{runs_label(info['runs'])}, steps {info['window'][0]}..{info['window'][1]} "
             f"({info['samples']} samples)")
fig.tight_layout()
fig.savefig(sys.argv[3], dpi=110)
