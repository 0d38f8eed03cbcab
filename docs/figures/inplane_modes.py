"""In-plane modes 8 and 10 at the 227 kg trim: trim amplitudes and the energy change's scaling with u_g.

Run from the repository root: python docs/figures/inplane_modes.py CONTROLLER.npz
"""
import numpy as np
from flexase.aero.gust import darpa_intensity, GustShape
from flexase.analyses.contributions import energy_contributions
from flexase.model import load_model
from flexase.structure import build_structure
from flexase.synthesis.closed_loop import ClosedLoop
from flexase.solvers.trim import trimmed_aircraft
from flexase.fmi.controller_file import load_controller
import sys
structure = build_structure(load_model("models/flying_wing.toml"))
system, trim = trimmed_aircraft(structure, 150, [GustShape.cosine()])
lay = system.layout
el = list(system.modes.elastic)
x0 = trim.state
for j in (2, 3, 7, 8, 10):
    q2 = x0[lay.q2][el.index(j - 1)] if j - 1 in el else float("nan")
    print(f"mode {j}: trim q1 {x0[lay.q1][j-1]:+.4g}, trim q2 {q2:+.4g}")
loop = ClosedLoop(system, trim.state, trim.inputs, load_controller(sys.argv[1]))
for u in (0.2, 2.0):
    sim = loop.simulate(20.0, 0.02, gust=lambda t: [darpa_intensity(t, 1.0, u)])
    e = energy_contributions(system, sim.t, sim.integration.x, loop.x_trim)
    x = sim.integration.x
    d1 = np.abs(x[:, lay.q1] - x0[lay.q1]).max(axis=0)
    print(f"u_g {u}: " + ", ".join(f"q1_{j} {e.q1_rms_J[j-1]:.4g} J (max |dq1| {d1[j-1]:.3g})" for j in (8, 10))
          + ", " + ", ".join(f"q2_{j} {e.q2_rms_J[j-1]:.4g} J" for j in (8, 10)))
