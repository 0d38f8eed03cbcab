"""``flexase trim``, ``stability``, ``response``, ``figures``: the free-flying aircraft."""

from __future__ import annotations

import numpy as np

from flexase.analyses.flight import simulate, stability, trim
from flexase.analyses.payload import payload_study
from flexase.cli.common import exit_status, finite_float, positive_int, print_report

__all__ = ["add_commands"]


def cmd_trim(args) -> int:
    r = trim(args.model, payload_kg=args.payload_kg, n_modes=args.n_modes, rigid=args.rigid)
    print_report(r, args.json,
                 f"{r.model} ({r.payload_kg:.1f} kg payload, {r.n_modes} modes): {r.message}\n"
                 f"  alpha {r.alpha_deg:.3f} deg   flap {r.flap_deg:.3f} deg   thrust {r.thrust_N:.2f} N "
                 f"({r.thrust_per_engine_N:.2f} N per engine)   tip deflection {r.tip_deflection_m:.3f} m")
    return 0 if r.converged else 1


def cmd_stability(args) -> int:
    r = stability(args.model, payload_kg=args.payload_kg, n_modes=args.n_modes, rigid=args.rigid)
    p = r.result.phugoid
    worst = r.eigenvalues[np.argmax(r.eigenvalues.real)]
    print_report(r, args.json,
                 f"{r.model} ({r.payload_kg:.1f} kg payload, {r.n_modes} modes): phugoid "
                 f"{p.eigenvalue.real:+.4f} {p.eigenvalue.imag:+.4f}i 1/s, {p.frequency_rad_s:.4f} rad/s, "
                 f"damping ratio {p.damping_ratio:+.4f}; {'unstable' if r.unstable else 'stable'}\n"
                 f"  largest real part: {worst.real:+.4f} {worst.imag:+.4f}i")
    return 0


def cmd_response(args) -> int:
    r = simulate(args.model, t_end=args.t_end, step=args.step, flap_pulse_deg=args.flap_pulse_deg,
                 pulse_duration_s=args.pulse_duration_s, payload_kg=args.payload_kg, n_modes=args.n_modes,
                 rigid=args.rigid, out=args.out)
    print_report(r, args.json, f"{r.status}; wrote {', '.join(r.files)} to {args.out}")
    return exit_status(r.status, r.success)


def cmd_figures(args) -> int:
    r = payload_study(args.model, points=args.points, n_modes=args.n_modes, out=args.out)
    boundary = r.flexible_boundary_kg
    print_report(r, args.json, f"wrote {', '.join(r.files)} to {args.out}; flexible phugoid unstable above "
                               f"{'n/a' if boundary is None else f'{boundary:.1f} kg'}")
    return 0


def add_commands(sub) -> None:
    for name, func, text in (("trim", cmd_trim, "level-flight trim of a free-flying aircraft"),
                             ("stability", cmd_stability, "linear stability about the trim (phugoid)")):
        p = sub.add_parser(name, help=text)
        p.add_argument("model", help="model file (TOML)")
        p.add_argument("--payload-kg", type=finite_float, default=None)
        p.add_argument("--rigid", action="store_true", help="the 6 rigid-body modes only")
        p.add_argument("--n-modes", type=positive_int, default=None,
                       help="6 rigid + symmetric elastic modes (default 150)")
        p.add_argument("--json", action="store_true")
        p.set_defaults(func=func)

    p = sub.add_parser("response", help="open-loop response of the trimmed aircraft to a flap pulse")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--payload-kg", type=finite_float, default=None)
    p.add_argument("--rigid", action="store_true")
    p.add_argument("--n-modes", type=positive_int, default=None)
    p.add_argument("--flap-pulse-deg", type=finite_float, default=2.0, help="pulse amplitude [deg]")
    p.add_argument("--pulse-duration-s", type=finite_float, default=1.0)
    p.add_argument("--t-end", type=finite_float, default=25.0, help="[s] (paper Fig. 10: 25 s)")
    p.add_argument("--step", type=finite_float, default=0.02, help="time step [s]")
    p.add_argument("--out", default="out/response")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_response)

    p = sub.add_parser("figures", help="trim and phugoid over payload: CSV + Fig. 5-7 PNGs")
    p.add_argument("model", help="model file (TOML), free-flying with a payload")
    p.add_argument("--out", default="out/figures", help="output folder")
    p.add_argument("--points", type=positive_int, default=11, help="payloads from 0 to the maximum")
    p.add_argument("--n-modes", type=positive_int, default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_figures)
