"""``flexase modes``, ``flexase static``, ``flexase flutter``: the structure and its flutter."""

from __future__ import annotations

from flexase.analyses.flutter import flutter
from flexase.analyses.structural import modes, static
from flexase.cli.common import finite_float, positive_int, print_report

__all__ = ["add_commands"]


def cmd_modes(args) -> int:
    report = modes(args.model, n_modes=args.n_modes, payload_kg=args.payload_kg)
    structure = report.structure
    lines = [f"{report.model}: {structure.mesh.n_nodes} nodes, {structure.mesh.n_elements} elements, "
             f"mass {structure.fe.total_mass:.2f} kg"]
    lines += [f"{i:4d}  {w:12.4f} rad/s  {f:10.4f} Hz  {t}" for i, (w, f, t) in
              enumerate(zip(report.frequencies_rad_s, report.frequencies_hz, report.mode_types), 1)]
    print_report(report, args.json, "\n".join(lines))
    return 0


def cmd_static(args) -> int:
    report = static(args.model, n_modes=args.n_modes, load_scale=args.load_scale)
    print_report(report, args.json,
                 f"{report.model}: {report.message} in {report.iterations} Newton iterations with "
                 f"{report.n_modes} modes\ntip position [m]: " + "  ".join(f"{x:.6f}" for x in report.tip_position_m))
    return 0 if report.converged else 1


def cmd_flutter(args) -> int:
    report = flutter(args.model, v_min=args.v_min, v_max=args.v_max, n_modes=args.n_modes, points=args.points,
                     air_density=args.air_density)
    if args.plot:
        from flexase.io.plots import plot_vg

        plot_vg(report.sweep, max_frequency=args.plot_max_frequency, path=args.plot)
    if report.flutter_speed_m_s is None:
        text = f"{report.model}: no flutter between {args.v_min} and {args.v_max} m/s ({report.n_modes} modes)"
    else:
        text = (f"{report.model}: flutter at {report.flutter_speed_m_s:.2f} m/s, "
                f"{report.flutter_frequency_rad_s:.2f} rad/s ({report.n_modes} modes, "
                f"rho = {report.air_density_kg_m3} kg/m^3)")
    print_report(report, args.json, text)
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("modes", help="natural frequencies and mode types")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--n-modes", type=positive_int, default=None)
    p.add_argument("--payload-kg", type=finite_float, default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_modes)

    p = sub.add_parser("static", help="nonlinear static solution under the model's loads")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--n-modes", type=positive_int, default=None)
    p.add_argument("--load-scale", type=finite_float, default=1.0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_static)

    p = sub.add_parser("flutter", help="p-method flutter sweep (linearised about the undeformed wing)")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--v-min", type=finite_float, default=50.0, help="lowest airspeed [m/s]")
    p.add_argument("--v-max", type=finite_float, default=250.0, help="highest airspeed [m/s]")
    p.add_argument("--n-modes", type=positive_int, default=None, help="default 12")
    p.add_argument("--points", type=positive_int, default=41, help="airspeeds in the sweep")
    p.add_argument("--air-density", type=finite_float, default=None, help="override [kg/m^3]")
    p.add_argument("--plot", default=None, help="write the V-g / V-f plot to this PNG")
    p.add_argument("--plot-max-frequency", type=finite_float, default=None,
                   help="plot only branches below this frequency [rad/s]")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_flutter)
