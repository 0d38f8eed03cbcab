"""Table 4 gap (u_g 2 m/s, t_g 1 s): measured hypotheses, paper design, 150 modes.

Run from the repository root: python docs/figures/table4_hypotheses.py CONTROLLER.npz OUT.json
(CONTROLLER.npz: the design/controller.npz of a `flexase reproduce` run).
"""
import json
import sys
import time

from flexase.aero.gust import darpa_intensity, GustShape
from flexase.analyses.contributions import _time_rms
from flexase.model import load_model
from flexase.structure import build_structure
from flexase.synthesis.closed_loop import ClosedLoop
from flexase.solvers.trim import trimmed_aircraft
from flexase.fmi.controller_file import load_controller

PAPER = {"q1_2": 2.83e4, "q2_7": 2.12e3, "q1_3": 3.51e2, "q1_7": 6.25e1,
         "q1_8": 1e-6, "q2_8": 1e-6, "q1_10": 1e-6, "q2_10": 1e-6}
ctrl_path, out_path = sys.argv[1], sys.argv[2]
structure = build_structure(load_model("models/flying_wing.toml"))
controller = load_controller(ctrl_path)
results = {}
loops = {}


def loop_for(n_modes, shape):
    key = (n_modes, shape)
    if key not in loops:
        system, trim = trimmed_aircraft(structure, n_modes, [getattr(GustShape, shape)()])
        loops[key] = ClosedLoop(system, trim.state, trim.inputs, controller)
    return loops[key]


def energies(loop, t, x, window, reading):
    lay = loop.system.layout
    keep = t <= window * (1 + 1e-12)
    t, x = t[keep], x[keep]
    x0 = loop.x_trim
    out = {}
    for fam, sl in (("q1", lay.q1), ("q2", lay.q2)):
        q, q0 = x[:, sl], x0[sl]
        e = {"change": 0.5 * (q ** 2 - q0 ** 2),             # the paper's words, flexase's Table 4
             "total": 0.5 * q ** 2,                          # not relative to the trim
             "deviation": 0.5 * (q - q0) ** 2}[reading]      # energy of the deviation
        rms = _time_rms(t, e)
        if fam == "q1":
            for j in (2, 3, 7, 8, 10):
                out[f"q1_{j}"] = float(rms[j - 1])
        else:
            el = list(loop.system.modes.elastic)
            for j in (7, 8, 10):
                out[f"q2_{j}"] = float(rms[el.index(j - 1)])
    return out


def case(name, n_modes=150, shape="cosine", u_g=2.0, t_end=60.0, windows=(20.0,), readings=("change",)):
    c0 = time.process_time()
    loop = loop_for(n_modes, shape)
    sim = loop.simulate(t_end, 0.02, gust=lambda t: [darpa_intensity(t, 1.0, u_g)])
    t, x = sim.t, sim.integration.x
    for w in windows:
        for r in readings:
            e = energies(loop, t, x, w, r)
            label = f"{name} | window {w:g} s | {r}"
            results[label] = {k: v for k, v in e.items()}
            ratio = {k: PAPER[k] / v for k, v in e.items() if k in ("q1_2", "q2_7", "q1_3", "q1_7")}
            rank = sorted(("q1_2", "q2_7", "q1_3", "q1_7"), key=lambda k: -e[k])
            print(f"{label}: " + ", ".join(f"{k} {v:.4g}" for k, v in e.items())
                  + " | paper/ours " + ", ".join(f"{k} {v:.3g}" for k, v in ratio.items())
                  + f" | ranking {rank} | status {sim.integration.status[:30]}", flush=True)
    print(f"   ({name}: {time.process_time() - c0:.1f} s CPU)", flush=True)


case("baseline (eq. 45 cosine, u_g 2)", windows=(5.0, 10.0, 20.0, 40.0, 60.0),
     readings=("change", "total", "deviation"))
case("no 1/2 in the spanwise factor (u_g 4 with eq. 45 cosine)", u_g=4.0, t_end=20.0)
case("spanwise 1-cos, peak 1 (one_minus_cos)", shape="one_minus_cos", t_end=20.0)
case("spanwise uniform, peak 1", shape="uniform", t_end=20.0)
case("up-gust (u_g = -2)", u_g=-2.0, t_end=20.0)
for n in (100, 200):
    case(f"{n} modes", n_modes=n, t_end=20.0)
json.dump(results, open(out_path, "w"), indent=1)
