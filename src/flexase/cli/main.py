"""Command-line interface: ``flexase <command> MODEL [options]``.

Every command prints a human summary, or with ``--json`` one JSON object
whose keys are part of the interface.  A bad model file or option prints one
line naming what is wrong and exits with status 2 (no traceback); a solver
that does not converge exits with status 1 after printing its result.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from flexase.model import ModelError, load_model

DEFAULT_TRIM_MODES = 150
"""Modes (6 rigid + 144 symmetric) for the free-flying aircraft commands
unless told: trim angle within 0.005 deg and flap within 0.05 deg of the
300-mode answer (convergence table in README)."""

DEFAULT_STATIC_MODES = 150
"""Modes for ``flexase static`` unless told (elastica study: <= 0.1% at
P L^2/EI = 1..10; see tests/test_statics.py)."""


class UsageError(Exception):
    """A command-line value out of range."""


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _finite_float(text: str) -> float:
    value = float(text)
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def _structure(args):
    from flexase.structure import build_structure

    model = load_model(args.model)
    payload = getattr(args, "payload_kg", None)
    if payload is not None:
        from flexase.model import with_payload
        model = with_payload(model, payload)
    return model, build_structure(model)


def cmd_modes(args) -> int:
    model, structure = _structure(args)
    modes = structure.modes
    n = modes.n_modes if args.n_modes is None else args.n_modes
    if n > modes.n_modes:
        raise UsageError(f"--n-modes {n}: the model has only {modes.n_modes} modes")
    freqs = modes.omega[:n]
    types = modes.mode_types()[:n]
    result = {
        "model": model.name,
        "n_modes": n,
        "frequencies_rad_s": [float(w) for w in freqs],
        "frequencies_hz": [float(w / (2 * np.pi)) for w in freqs],
        "mode_types": types,
        "total_mass_kg": structure.fe.total_mass,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{model.name}: {structure.mesh.n_nodes} nodes, {structure.mesh.n_elements} elements, "
              f"mass {structure.fe.total_mass:.2f} kg")
        for i, (w, t) in enumerate(zip(freqs, types), 1):
            print(f"{i:4d}  {w:12.4f} rad/s  {w / (2 * np.pi):10.4f} Hz  {t}")
    return 0


def cmd_static(args) -> int:
    from flexase.solvers.statics import model_loads, solve_static

    model, structure = _structure(args)
    if structure.fe.free:
        raise UsageError(f"{args.model}: 'static' needs a clamped model (boundary = \"clamped\"); "
                         "a free-flying model is trimmed instead")
    available = structure.modes.n_modes
    n = min(DEFAULT_STATIC_MODES, available) if args.n_modes is None else args.n_modes
    if n > available:
        raise UsageError(f"--n-modes {n}: the model has only {available} modes")
    modes = structure.intrinsic(n)
    sol = solve_static(structure, modes, model_loads(structure, args.load_scale))
    if "tip" not in model.node_sets:
        raise UsageError(f"{args.model}: the model has no node set 'tip'")
    tip = structure.mesh.node(model.node_sets["tip"][0])
    result = {
        "model": model.name,
        "converged": bool(sol.converged),
        "message": sol.message,
        "n_modes": n,
        "load_scale": args.load_scale,
        "iterations": sol.iterations,
        "tip_position_m": [float(x) for x in sol.shape.positions[tip]],
        "node_positions_m": sol.shape.positions.tolist(),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{model.name}: {sol.message} in {sol.iterations} Newton iterations with {n} modes")
        print("tip position [m]: " + "  ".join(f"{x:.6f}" for x in sol.shape.positions[tip]))
    return 0 if sol.converged else 1


def cmd_flutter(args) -> int:
    from flexase.analyses.flutter import flutter_sweep, plot_vg

    model, structure = _structure(args)
    available = structure.modes.n_modes
    if args.n_modes > available:
        raise UsageError(f"--n-modes {args.n_modes}: the model has only {available} modes")
    if not 0.0 < args.v_min < args.v_max:
        raise UsageError(f"need 0 < --v-min < --v-max, got {args.v_min}, {args.v_max}")
    result = flutter_sweep(structure, args.n_modes, args.v_min, args.v_max, n_points=args.points,
                           air_density=args.air_density)
    if args.plot:
        plot_vg(result, args.plot, max_frequency=args.plot_max_frequency)
    out = {
        "model": model.name,
        "flutter_speed_m_s": result.flutter_speed,
        "flutter_frequency_rad_s": result.flutter_frequency,
        "n_modes": result.n_modes,
        "air_density_kg_m3": result.air_density,
        "v_min_m_s": args.v_min,
        "v_max_m_s": args.v_max,
    }
    if args.json:
        print(json.dumps(out))
    elif result.flutter_speed is None:
        print(f"{model.name}: no flutter between {args.v_min} and {args.v_max} m/s ({args.n_modes} modes)")
    else:
        print(f"{model.name}: flutter at {result.flutter_speed:.2f} m/s, "
              f"{result.flutter_frequency:.2f} rad/s ({args.n_modes} modes, rho = {result.air_density} kg/m^3)")
    return 0


def _aircraft_system(args, structure):
    from flexase.dynamics.system import AeroelasticSystem

    if not structure.fe.free:
        raise UsageError(f"{args.model}: '{args.command}' needs a free-flying model (boundary = \"free\")")
    n_sym = int(np.sum((structure.modes.symmetry == 1) & ~structure.modes.rigid))
    available = 6 + n_sym
    n = 6 if args.rigid else (min(DEFAULT_TRIM_MODES, available) if args.n_modes is None else args.n_modes)
    if args.rigid and args.n_modes not in (None, 6):
        raise UsageError("--rigid uses the 6 rigid-body modes; drop --n-modes")
    if n < 6 or n > available:
        raise UsageError(f"--n-modes {n}: need 6 (rigid) to {available} (6 rigid + every symmetric mode)")
    return AeroelasticSystem(structure, structure.intrinsic(n, symmetric_only=True)), n


def _trim_dict(model, result, n):
    return {
        "model": model.name,
        "converged": result.converged,
        "message": result.message,
        "n_modes": n,
        "payload_kg": model.payload.mass if model.payload else 0.0,
        "alpha_deg": result.alpha_deg,
        "pitch_deg": result.pitch_deg,
        "thrust_N": result.thrust_N,
        "thrust_per_engine_N": result.thrust_per_engine_N,
        "flap_deg": result.flap_deg,
        "tip_deflection_m": result.tip_deflection_m,
        "iterations": result.iterations,
    }


def cmd_trim(args) -> int:
    from flexase.solvers.trim import trim

    model, structure = _structure(args)
    system, n = _aircraft_system(args, structure)
    result = trim(system)
    out = _trim_dict(model, result, n)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{model.name} ({out['payload_kg']:.1f} kg payload, {n} modes): {result.message}")
        print(f"  alpha {result.alpha_deg:.3f} deg   flap {result.flap_deg:.3f} deg   "
              f"thrust {result.thrust_N:.2f} N ({result.thrust_per_engine_N:.2f} N per engine)   "
              f"tip deflection {result.tip_deflection_m:.3f} m")
    return 0 if result.converged else 1


def cmd_stability(args) -> int:
    from flexase.analyses.stability import stability
    from flexase.solvers.trim import trim

    model, structure = _structure(args)
    system, n = _aircraft_system(args, structure)
    result = trim(system)
    if not result.converged:
        print(f"flexase: error: trim did not converge: {result.message}", file=sys.stderr)
        return 1
    st = stability(system, result)
    out = {
        "model": model.name,
        "n_modes": n,
        "payload_kg": model.payload.mass if model.payload else 0.0,
        "eigenvalues": [[float(lam.real), float(lam.imag)] for lam in st.eigenvalues],
        "phugoid": st.phugoid.as_dict(),
        "unstable": st.unstable,
        "trim": _trim_dict(model, result, n),
    }
    if args.json:
        print(json.dumps(out))
    else:
        p = st.phugoid
        print(f"{model.name} ({out['payload_kg']:.1f} kg payload, {n} modes): phugoid "
              f"{p.eigenvalue.real:+.4f} {p.eigenvalue.imag:+.4f}i 1/s, {p.frequency_rad_s:.4f} rad/s, "
              f"damping ratio {p.damping_ratio:+.4f}; {'unstable' if st.unstable else 'stable'}")
        worst = st.eigenvalues[np.argmax(st.eigenvalues.real)]
        print(f"  largest real part: {worst.real:+.4f} {worst.imag:+.4f}i")
    return 0


def cmd_figures(args) -> int:
    from pathlib import Path

    from flexase.analyses import payload as analysis
    from flexase.io import plots

    model = load_model(args.model)
    if model.boundary != "free" or model.payload is None:
        raise UsageError(f"{args.model}: 'figures' needs a free-flying model with a [payload]")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    payloads = np.linspace(0.0, model.payload.max_mass, args.points)
    n = DEFAULT_TRIM_MODES if args.n_modes is None else args.n_modes
    rigid = analysis.payload_sweep(model, payloads, 6)
    flexible = analysis.payload_sweep(model, payloads, n)
    analysis.write_sweep_csv(out / "trim_sweep.csv", rigid, flexible)
    boundary = analysis.stability_boundary(flexible)
    plots.plot_trim_vs_payload(out / "trim_vs_payload.png", rigid, flexible,
                               reference_thrust=analysis.PATIL_THRUST_PER_ENGINE,
                               reference_curves=analysis.PATIL_CURVES)
    from flexase.structure import build_structure
    mesh = build_structure(model).mesh
    plots.plot_trim_shapes(out / "trim_shapes.png", flexible, mesh.positions, plots.mesh_chains(mesh))
    plots.plot_root_locus(out / "root_locus.png", rigid, flexible, boundary)
    summary = {
        "n_modes": n,
        "payloads_kg": payloads.tolist(),
        "flexible_boundary_kg": boundary,
        "flexible_boundary_fraction": None if boundary is None else boundary / model.payload.max_mass,
        "rigid_boundary_kg": analysis.stability_boundary(rigid),
        "files": sorted(p.name for p in out.iterdir()),
    }
    print(json.dumps(summary) if args.json else
          f"wrote {', '.join(summary['files'])} to {out}; flexible phugoid unstable above "
          f"{'n/a' if boundary is None else f'{boundary:.1f} kg'}")
    return 0


def cmd_response(args) -> int:
    from pathlib import Path

    from flexase.io import plots
    from flexase.analyses.response import FlapPulse, open_loop_response
    from flexase.solvers.trim import trim

    model, structure = _structure(args)
    system, n = _aircraft_system(args, structure)
    if args.t_end <= 0 or args.step <= 0:
        raise UsageError("--t-end and --step must be positive")
    result = trim(system)
    if not result.converged:
        print(f"flexase: error: trim did not converge: {result.message}", file=sys.stderr)
        return 1
    pulse = FlapPulse(args.flap_pulse_deg, args.pulse_duration_s)
    sim, hist = open_loop_response(system, result, pulse, args.t_end, args.step)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    hist.write_csv(out / "response.csv")
    plots.plot_time_series(out / "response.png", hist.t, {
        "flap [deg]": hist.flap_deg, "forward speed u [m/s]": hist.u, "vertical speed w [m/s]": hist.w,
        "pitch [deg]": hist.pitch_deg, "altitude [m]": hist.z, "tip height [m]": hist.tip_z},
        title=f"{model.name}: {model.payload.mass if model.payload else 0:.0f} kg payload, {n} modes")
    picks = np.unique(np.searchsorted(sim.t, np.linspace(0.0, sim.t[-1], 6)).clip(0, len(sim.t) - 1))
    plots.plot_flight_snapshots(out / "snapshots.png", [system.shape(sim.x[i]).positions for i in picks],
                                sim.t[picks], plots.mesh_chains(structure.mesh))
    summary = {"status": sim.status, "t_end_s": float(sim.t[-1]), "n_modes": n,
               "max_pitch_deg": float(np.nanmax(np.abs(hist.pitch_deg))),
               "files": ["response.csv", "response.png", "snapshots.png"]}
    print(json.dumps(summary) if args.json else f"{sim.status}; wrote {', '.join(summary['files'])} to {out}")
    return 0 if sim.success else 1


def cmd_cosim(args) -> int:
    from pathlib import Path

    from flexase.fmi.cosim import cosimulate

    for label, path in (("--plant", args.plant), ("--controller", args.controller)):
        if not Path(path).is_file():
            raise UsageError(f"{label} {path}: no such FMU (build them with: python build_fmu.py)")
    if args.step <= 0 or args.t_end <= 0:
        raise UsageError("--step and --t-end must be positive")
    gust = {}
    if args.gust_ug is not None or args.gust_tg is not None:
        if args.gust_ug is None or args.gust_tg is None or args.gust_tg <= 0:
            raise UsageError("a DARPA gust needs both --gust-ug U [m/s] and --gust-tg T [s] > 0")
        gust = {"gust_shape": 1, "darpa_u_g_m_s": args.gust_ug, "darpa_t_g_s": args.gust_tg,
                "darpa_start_s": args.gust_start}
    width = 40
    tty = sys.stderr.isatty()
    shown = [-1]

    def progress(t, t_end):
        done = int(width * t / t_end) if t_end else width
        if args.quiet or done == shown[0] or (not tty and done % 10):
            return True
        shown[0] = done
        bar = f"[{'#' * done}{'.' * (width - done)}] t = {t:7.2f} / {t_end:.2f} s"
        print(f"\r{bar}" if tty else bar, end="" if tty else "\n", file=sys.stderr, flush=True)
        return True

    result = cosimulate(args.plant, args.controller, step=args.step, t_end=args.t_end, gust=gust or None,
                        input_csv=args.input, start_at_trim=not args.no_trim, progress=progress,
                        out_dir=args.out)
    if not args.quiet and tty:
        print(file=sys.stderr)
    summary = {"status": result.status, "completed": result.completed, "rows": len(result),
               "out": str(args.out), "messages": list(result.messages)}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{result.status}: {len(result)} rows written to {args.out}")
    return 0 if result.completed else 1


def _write_rows_csv(path, rows: list[dict]) -> None:
    import csv

    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def cmd_contributions(args) -> int:
    from pathlib import Path

    from flexase.io import plots
    from flexase.aero.gust import darpa_intensity
    from flexase.synthesis.closed_loop import darpa_closed_loop
    from flexase.analyses.contributions import energy_contributions, nonlinear_contributions
    from flexase.dynamics.tensor_form import TensorSystem

    if args.t_end <= 0 or args.step <= 0 or args.gust_tg <= 0:
        raise UsageError("--t-end, --step and --gust-tg must be positive")
    model, structure = _structure(args)
    n = _closed_loop_modes(args, structure)
    _, controller = _controller_for(args, n, args.out)
    loop = darpa_closed_loop(structure, controller, n)
    system = loop.system
    if args.rows:
        for name in args.rows:  # before the simulation
            system.state_index(name)
    sim = loop.simulate(args.t_end, args.step, gust=lambda t: [darpa_intensity(t, args.gust_tg, args.gust_ug)])
    t, states = sim.t, sim.integration.x
    energy = energy_contributions(system, t, states, loop.x_trim)
    top1 = int(np.argmax(energy.q1_rms_J))
    top2 = int(np.nanargmax(energy.q2_rms_J))
    rows = args.rows or ([f"q1_{j + 1}" for j in sorted(np.argsort(-energy.q1_rms_J)[:3])] + [f"q2_{top2 + 1}"])
    tensor = TensorSystem(structure, system.modes, gust_shapes=system.gust_shapes)
    table = nonlinear_contributions(tensor, t, states, sim.plant_inputs, sim.gusts, loop.x_trim, loop.u_trim,
                                    rows, top=args.top, remainder_system=system)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _write_rows_csv(out / "energy_contributions.csv", energy.rows())
    _write_rows_csv(out / "nonlinear_contributions.csv", table.as_rows())
    scale, per = (abs(args.gust_ug), " / |u_g|") if args.gust_ug else (1.0, "")
    plots.plot_time_series(out / "modal_amplitudes.png", t, {
        f"({name} - trim){per}": (states[:, i] - loop.x_trim[i]) / scale
        for name, i in ((name, system.state_index(name)) for name in (f"q1_{top1 + 1}", f"q2_{top2 + 1}"))},
        title=f"{model.name}: DARPA gust u_g = {args.gust_ug:g} m/s, t_g = {args.gust_tg:g} s, {n} modes")
    summary = {
        "status": sim.integration.status, "t_end_s": float(t[-1]), "n_modes": n,
        "gust_ug_m_s": args.gust_ug, "gust_tg_s": args.gust_tg,
        "energy": energy.rows(),
        "nonlinear": {"rows": table.rows, "pairs": table.pairs, "rms": table.rms.tolist(),
                      "other_rms": table.other_rms.tolist(), "total_rms": table.total_rms.tolist()},
        "files": ["energy_contributions.csv", "nonlinear_contributions.csv", "modal_amplitudes.png"],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{sim.integration.status}; {n} modes; largest energy changes (r.m.s., J):")
        for row in sorted(energy.rows(), key=lambda r: -r["q1_rms_J"])[:5]:
            q2 = "-" if row["q2_rms_J"] is None else f"{row['q2_rms_J']:.3g}"
            print(f"  mode {row['mode']:3d} {row['type']:16s} q1 {row['q1_rms_J']:.3g}  q2 {q2}")
        print(f"wrote {', '.join(summary['files'])} to {out}")
    return 0 if sim.integration.success else 1


def _controller_for(args, n: int, out):
    """(path, loaded controller) of ``--controller``, or of one designed now
    into ``out``/controller.npz."""
    from pathlib import Path

    from flexase.fmi.controller_file import load_controller
    from flexase.synthesis.hinf import design_controller_file

    if args.controller is not None:
        path = Path(args.controller)
        if not path.is_file():
            raise UsageError(f"--controller {path}: no such controller file")
        if path.suffix.lower() == ".fmu":
            raise UsageError(f"--controller {path}: give the controller file (.npz) the FMU was built from "
                             "(it is inside the FMU as resources/controller.npz), not the FMU")
        return path, load_controller(path)  # a bad file fails here, with its reason
    path = Path(out) / "controller.npz"
    print(f"flexase: designing the H-infinity controller into {path} (reuse it with --controller)",
          file=sys.stderr)
    Path(out).mkdir(parents=True, exist_ok=True)
    design_controller_file(args.model, path, payload_kg=args.payload_kg, n_modes=n)
    return path, load_controller(path)


def _closed_loop_modes(args, structure) -> int:
    from flexase.fmi.plant import DEFAULT_ELASTIC_MODES_FREE

    if not structure.fe.free:
        raise UsageError(f"{args.model}: '{args.command}' needs a free-flying model (boundary = \"free\")")
    n = 6 + DEFAULT_ELASTIC_MODES_FREE if args.n_modes is None else args.n_modes
    available = 6 + int(np.sum((structure.modes.symmetry == 1) & ~structure.modes.rigid))
    if not 7 <= n <= available:
        raise UsageError(f"--n-modes {n}: need 7 to {available} (6 rigid + at least one symmetric mode)")
    return n


def cmd_gust_boundary(args) -> int:
    from pathlib import Path

    from flexase.io import plots
    from flexase.synthesis.closed_loop import darpa_closed_loop
    from flexase.analyses.gust_boundary import OUTCOMES, SETTLE_WINDOW, GustCaseRunner, sweep

    if args.t_end <= 0 or args.step <= 0 or min(args.tg) <= 0:
        raise UsageError("--t-end, --step and every --tg must be positive")
    if not 0 < args.settle_fraction < 1 or args.attitude_limit_deg <= 0:
        raise UsageError("--settle-fraction must lie in (0, 1) and --attitude-limit-deg be positive")
    settled_from = 1.0 - SETTLE_WINDOW
    if max(args.tg) >= settled_from * args.t_end:
        raise UsageError(f"--t-end {args.t_end:g}: the last {SETTLE_WINDOW:.0%} of the run must come after the "
                         f"longest gust (--tg {max(args.tg):g}); use --t-end > {max(args.tg) / settled_from:g}")
    model, structure = _structure(args)
    n = _closed_loop_modes(args, structure)
    out = Path(args.out)
    controller_path, controller = _controller_for(args, n, out)
    runner = GustCaseRunner(darpa_closed_loop(structure, controller, n))
    out.mkdir(parents=True, exist_ok=True)

    def report(case):
        if not args.json:
            print(f"  u_g {case.u_g_m_s:6.3g} m/s  t_g {case.t_g_s:6.3g} s  {case.outcome:9s} {case.status}",
                  flush=True)

    cases = sweep(args.model, controller_path, args.ug, args.tg, n_modes=n, t_end=args.t_end, step=args.step,
                  payload_kg=args.payload_kg, workers=args.workers, csv_path=out / "gust_boundary.csv",
                  on_case=report, runner=runner, attitude_limit_deg=args.attitude_limit_deg,
                  settle_fraction=args.settle_fraction)
    plots.plot_gust_boundary(out / "gust_boundary.png", cases,
                             title=f"{model.name}: closed loop, DARPA gusts, {n} modes, {args.t_end:g} s")
    from dataclasses import asdict

    def finite_or_none(value):
        return None if isinstance(value, float) and not np.isfinite(value) else value

    summary = {"n_modes": n, "t_end_s": args.t_end,
               "cases": [{k: finite_or_none(v) for k, v in asdict(c).items()} for c in cases],
               "files": ["gust_boundary.csv", "gust_boundary.png"]}
    if args.json:
        print(json.dumps(summary))
    else:
        counts = {o: sum(c.outcome == o for c in cases) for o in OUTCOMES}
        print(f"{counts}; wrote {', '.join(summary['files'])} to {out}")
    return 0


def _response(sys, omega, output: int, inp: int) -> np.ndarray:
    """Complex frequency response (m,) of one channel of a StateSpace."""
    return np.asarray(sys[output, inp](1j * np.asarray(omega)), complex).ravel()


def cmd_design(args) -> int:
    from pathlib import Path

    from flexase.io import plots
    from flexase.synthesis.hinf import design_for_structure, save_design
    from flexase.dynamics.measurements import measure
    from flexase.synthesis.reduction import balanced_reduction, stable_hankel_singular_values

    model, structure = _structure(args)
    n = _closed_loop_modes(args, structure)
    if args.order < 2:
        raise UsageError("--order must be at least 2")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    system, result, design = design_for_structure(structure, n, args.order)
    save_design(out / "controller.npz", design, system, result, measure(system, result.state, result.state))
    full = design.full_model
    full_ss = full.statespace()
    hsv = stable_hankel_singular_values(full_ss)
    reduced = {"truncate": design.reduced_model, "matchdc": balanced_reduction(full_ss, args.order, "matchdc")}
    controls = list(system.control_names)
    inp = controls.index("flap_symmetric") if "flap_symmetric" in controls else 0
    quantities = {m.name: m.quantity for m in model.measurements}
    names = full.measurement_names
    v3 = [i for i, name in enumerate(names) if quantities.get(name) == "v3"]
    output = v3[0] if v3 else 0
    to_alpha = -np.degrees(1.0) / system.airspeed if v3 else 1.0  # d alpha = -d v3 / V
    omega = np.logspace(-2, 2, 300)
    curves = {"full order": _response(full_ss, omega, output, inp) * to_alpha}
    labels = {"truncate": "balanced truncation", "matchdc": "residualisation"}
    errors, low_errors, dc_errors = {}, {}, {}
    band, low = omega <= 10.0, omega <= 1.0
    dc_full = np.asarray(full_ss[output, inp].dcgain()).item()
    for method, reduced_ss in reduced.items():
        g = _response(reduced_ss, omega, output, inp) * to_alpha
        curves[f"{labels[method]}, {args.order} states"] = g
        ref = curves["full order"]
        errors[method] = float(np.abs(g - ref)[band].max() / np.abs(ref[band]).max())
        low_errors[method] = float(np.abs(g - ref)[low].max() / np.abs(ref[low]).max())
        dc = np.asarray(reduced_ss[output, inp].dcgain()).item()
        dc_errors[method] = float(abs(dc - dc_full) / abs(dc_full))
    unit = "deg/deg" if v3 else ""
    what = "angle of attack (-v3/V)" if v3 else names[output]
    plots.plot_hankel(out / "hankel.png", hsv, title=f"{model.name}: stable part, {len(full.a)} states")
    plots.plot_bode(out / "bode.png", omega, curves, unit=unit,
                    title=f"{controls[inp] if controls else 'input 0'} to {what}")
    plots.plot_poles(out / "poles.png", design.open_loop_poles_full, design.poles_full,
                     title=f"{model.name}: full-order poles, |s| < 2 rad/s")
    unstable = design.open_loop_poles_full[design.open_loop_poles_full.real > 1e-9]
    summary = {
        "n_modes": n, "n_states_full": len(full.a), "order": design.order,
        "gamma": design.gamma, "gamma_opt": design.gamma_opt,
        "stable": design.stable, "slowest_decay_1_s": float(-design.poles_full.real.max()),
        "open_loop_unstable": [[float(p.real), float(p.imag)] for p in unstable],
        "hinf_norm": design.hinf_norm, "hinf_norm_full": design.hinf_norm_full,
        "hankel_singular_values": [float(h) for h in hsv[:20]],
        "bode_error": errors, "bode_error_below_1_rad_s": low_errors, "dc_gain_error": dc_errors,
        "files": ["controller.npz", "hankel.png", "bode.png", "poles.png"],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"gamma {design.gamma:.4g} (optimum {design.gamma_opt:.4g}), {design.order}-state design model "
              f"of {len(full.a)}; full-order closed loop slowest decay {summary['slowest_decay_1_s']:.3f} 1/s; "
              f"Bode error (<= 10 rad/s) truncation {errors['truncate']:.2%}, residualisation "
              f"{errors['matchdc']:.2%}; wrote {', '.join(summary['files'])} to {out}")
    return 0


def cmd_gust_response(args) -> int:
    from pathlib import Path

    from flexase.io import plots
    from flexase.synthesis.closed_loop import darpa_closed_loop
    from flexase.analyses.gust_response import gust_responses, write_csv

    if args.t_end <= 0 or args.step <= 0 or args.gust_tg <= 0:
        raise UsageError("--t-end, --step and --gust-tg must be positive")
    if any(u == 0.0 for u in args.ug):
        raise UsageError("--ug: every gust strength must be non-zero (responses are divided by it)")
    model, structure = _structure(args)
    n = _closed_loop_modes(args, structure)
    out = Path(args.out)
    _, controller = _controller_for(args, n, out)
    loop = darpa_closed_loop(structure, controller, n)
    states = args.states if args.states is not None else ["q1_2", f"q2_{int(loop.system.modes.elastic[0]) + 1}"]
    names, units, responses = gust_responses(loop, args.ug, args.gust_tg, args.t_end, args.step, states)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "gust_response.csv", names, units, responses)
    plots.plot_gust_responses(out / "gust_response.png", names, units, responses,
                              title=f"{model.name}: closed loop, DARPA gust t_g = {args.gust_tg:g} s, {n} modes")
    summary = {
        "n_modes": n, "gust_tg_s": args.gust_tg, "channels": names, "units": units,
        "cases": [{"u_g_m_s": r.u_g_m_s, "status": r.status, "t_end_s": float(r.t[-1]),
                   "peak_per_unit": dict(zip(names, map(float, np.abs(r.per_unit).max(axis=0)))),
                   "nonlinearity": dict(zip(names, map(float, r.nonlinearity)))} for r in responses],
        "files": ["gust_response.csv", "gust_response.png"],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        for case in summary["cases"]:
            worst = max(case["nonlinearity"], key=case["nonlinearity"].get)
            print(f"u_g {case['u_g_m_s']:g} m/s: {case['status']}; largest departure from the linear loop "
                  f"{case['nonlinearity'][worst]:.1%} ({worst})")
        print(f"wrote {', '.join(summary['files'])} to {out}")
    return 0 if all(r.status == "completed" for r in responses) else 1


def _aircraft_arguments(p, out: str) -> None:
    """Options shared by the free-flying controller commands."""
    p.add_argument("model", help="model file (TOML), free-flying")
    p.add_argument("--payload-kg", type=_finite_float, default=None)
    p.add_argument("--n-modes", type=_positive_int, default=None, help="default: the plant FMU's basis")
    p.add_argument("--out", default=out)
    p.add_argument("--json", action="store_true")


def _closed_loop_arguments(p, t_end: float, out: str) -> None:
    """Options shared by the in-process closed-loop commands."""
    _aircraft_arguments(p, out)
    p.add_argument("--controller", default=None, help="controller file (.npz); designed if omitted")
    p.add_argument("--t-end", type=_finite_float, default=t_end, help="[s]")
    p.add_argument("--step", type=_finite_float, default=0.02, help="time step [s]")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flexase", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("modes", help="natural frequencies and mode types")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--n-modes", type=_positive_int, default=None)
    p.add_argument("--payload-kg", type=_finite_float, default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_modes)

    p = sub.add_parser("static", help="nonlinear static solution under the model's loads")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--n-modes", type=_positive_int, default=None)
    p.add_argument("--load-scale", type=_finite_float, default=1.0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_static)

    p = sub.add_parser("flutter", help="p-method flutter sweep (linearised about the undeformed wing)")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--v-min", type=_finite_float, default=50.0, help="lowest airspeed [m/s]")
    p.add_argument("--v-max", type=_finite_float, default=250.0, help="highest airspeed [m/s]")
    p.add_argument("--n-modes", type=_positive_int, default=12)
    p.add_argument("--points", type=_positive_int, default=41, help="airspeeds in the sweep")
    p.add_argument("--air-density", type=_finite_float, default=None, help="override [kg/m^3]")
    p.add_argument("--plot", default=None, help="write the V-g / V-f plot to this PNG")
    p.add_argument("--plot-max-frequency", type=_finite_float, default=None,
                   help="plot only branches below this frequency [rad/s]")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_flutter)

    for name, func, text in (("trim", cmd_trim, "level-flight trim of a free-flying aircraft"),
                             ("stability", cmd_stability, "linear stability about the trim (phugoid)")):
        p = sub.add_parser(name, help=text)
        p.add_argument("model", help="model file (TOML)")
        p.add_argument("--payload-kg", type=_finite_float, default=None)
        p.add_argument("--rigid", action="store_true", help="the 6 rigid-body modes only")
        p.add_argument("--n-modes", type=_positive_int, default=None,
                       help=f"6 rigid + symmetric elastic modes (default {DEFAULT_TRIM_MODES})")
        p.add_argument("--json", action="store_true")
        p.set_defaults(func=func)

    p = sub.add_parser("response", help="open-loop response of the trimmed aircraft to a flap pulse")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--payload-kg", type=_finite_float, default=None)
    p.add_argument("--rigid", action="store_true")
    p.add_argument("--n-modes", type=_positive_int, default=None)
    p.add_argument("--flap-pulse-deg", type=_finite_float, default=2.0, help="pulse amplitude [deg]")
    p.add_argument("--pulse-duration-s", type=_finite_float, default=1.0)
    p.add_argument("--t-end", type=_finite_float, default=30.0, help="[s]")
    p.add_argument("--step", type=_finite_float, default=0.02, help="time step [s]")
    p.add_argument("--out", default="out/response")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_response)

    p = sub.add_parser("cosim", help="closed-loop co-simulation of the plant and controller FMUs (fmpy)")
    p.add_argument("--plant", default="dist/FlexibleAircraft.fmu", help="plant FMU")
    p.add_argument("--controller", default="dist/HinfController.fmu", help="controller FMU")
    p.add_argument("--step", type=_finite_float, default=0.01, help="communication step [s]")
    p.add_argument("--t-end", type=_finite_float, default=20.0, help="[s]")
    p.add_argument("--gust-ug", type=_finite_float, default=None, help="DARPA gust strength u_g [m/s]")
    p.add_argument("--gust-tg", type=_finite_float, default=None, help="DARPA gust duration t_g [s]")
    p.add_argument("--gust-start", type=_finite_float, default=0.0, help="DARPA gust start [s]")
    p.add_argument("--input", default=None, help="CSV of plant inputs over time")
    p.add_argument("--no-trim", action="store_true", help="start undeformed instead of at trim")
    p.add_argument("-o", "--out", default="out/cosim", help="folder for CSV and plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_cosim)

    p = sub.add_parser("design", help="H-infinity design at the trim: controller file + Fig. 11-13")
    _aircraft_arguments(p, out="out/design")
    p.add_argument("--order", type=_positive_int, default=20, help="states of the reduced design model")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("contributions",
                       help="modal energy and nonlinear-coupling contributions of a closed-loop DARPA gust "
                            "response (Tables 4-5)")
    _closed_loop_arguments(p, t_end=20.0, out="out/contributions")
    p.add_argument("--gust-ug", type=_finite_float, default=2.0, help="DARPA gust strength u_g [m/s]")
    p.add_argument("--gust-tg", type=_finite_float, default=1.0, help="DARPA gust duration t_g [s]")
    p.add_argument("--rows", nargs="+", default=None,
                   help="rates to analyse, e.g. q1_2 q1_3 q1_7 q2_7 (default: the 3 most energetic q1 "
                        "and the most energetic q2)")
    p.add_argument("--top", type=_positive_int, default=7,
                   help="list the pairs among the K largest of each rate in Table 5")
    p.set_defaults(func=cmd_contributions)

    p = sub.add_parser("gust-response",
                       help="closed-loop DARPA gust responses per unit strength vs the linear loop (Fig. 14-17, 20)")
    _closed_loop_arguments(p, t_end=20.0, out="out/gust_response")
    p.add_argument("--ug", type=_finite_float, nargs="+", default=[0.2, 1.0, 2.0],
                   help="gust strengths u_g [m/s]")
    p.add_argument("--gust-tg", type=_finite_float, default=1.0, help="DARPA gust duration t_g [s]")
    p.add_argument("--states", nargs="*", default=None,
                   help="modal amplitudes to plot, e.g. q1_2 q2_7 (default: forward rigid-body mode and "
                        "the first elastic mode's q2)")
    p.set_defaults(func=cmd_gust_response)

    p = sub.add_parser("gust-boundary",
                       help="closed-loop DARPA gusts over strength and duration: returned or diverged (Fig. 19)")
    _closed_loop_arguments(p, t_end=40.0, out="out/gust_boundary")
    p.add_argument("--ug", type=_finite_float, nargs="+", default=[0.5, 1.0, 2.0, 4.0, 6.0],
                   help="gust strengths u_g [m/s]")
    p.add_argument("--tg", type=_finite_float, nargs="+", default=[1.0, 2.0, 5.0, 10.0],
                   help="gust durations t_g [s]")
    p.add_argument("--attitude-limit-deg", type=_finite_float, default=45.0,
                   help="attitude change from the trim that counts as divergence [deg]")
    p.add_argument("--settle-fraction", type=_finite_float, default=0.2,
                   help="returned: every measurement's deviation over the last 20%% of the run below this "
                        "fraction of its peak")
    p.add_argument("--workers", type=_positive_int, default=1, help="worker processes")
    p.set_defaults(func=cmd_gust_boundary)

    p = sub.add_parser("figures", help="trim and phugoid over payload: CSV + Fig. 5-7 PNGs")
    p.add_argument("model", help="model file (TOML), free-flying with a payload")
    p.add_argument("--out", default="out/figures", help="output folder")
    p.add_argument("--points", type=_positive_int, default=11, help="payloads from 0 to the maximum")
    p.add_argument("--n-modes", type=_positive_int, default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_figures)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ModelError, UsageError) as err:
        print(f"flexase: error: {err}", file=sys.stderr)
        return 2
    except ValueError as err:
        from flexase.solvers.trim import TrimFailed

        print(f"flexase: error: {err}", file=sys.stderr)
        return 1 if isinstance(err, TrimFailed) else 2  # a solver that did not converge: 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
