"""``flexase design``, ``contributions``, ``gust-response``, ``gust-boundary``: the
H-infinity controller and the closed-loop gust analyses."""

from __future__ import annotations

from pathlib import Path

from flexase.analyses.contributions import READINGS, closed_loop_contributions
from flexase.analyses.design import design_hinf
from flexase.analyses.gust_boundary import OUTCOMES, gust_boundary
from flexase.analyses.gust_response import closed_loop_gust_responses
from flexase.cli.common import (aircraft_arguments, closed_loop_arguments, exit_status, finite_float, note,
                                positive_float, positive_int, print_report, spec_argument)
from flexase.cli.options import renamed_option

__all__ = ["add_commands"]


def _announce_design(args) -> None:
    if args.controller is None:
        note(f"designing the H-infinity controller into {Path(args.out) / 'controller.npz'} "
             "(reuse it with --controller)")


def _design_summary(r, out) -> str:
    cl = r.closed_loop
    lines = [f"{r.spec}: gamma {r.gamma:.4g} (optimum {r.gamma_opt:.4g}), {r.order}-state design model of "
             f"{r.n_states_full}; weighted norm {r.hinf_norm:.4g} (full order {r.hinf_norm_full:.4g})",
             f"full-order closed loop: slowest decay {cl['slowest_decay_1_s']:.3f} 1/s below "
             f"{cl['band_rad_s']:g} rad/s ({cl['slowest_decay_all_1_s']:.3f} 1/s over every pole), phugoid "
             f"damping ratio {cl['phugoid_damping_ratio']:.3f}"]
    gust = r.design_gust
    if gust is not None:
        peaks = ", ".join(f"{n} {v:.3g}" for n, v in gust["peak_commands"].items())
        lines.append(f"design gust u_g {gust['u_g_m_s']:g} m/s, t_g {gust['t_g_s']:g} s ({gust['status']}): "
                     f"peak command changes {peaks}")
    for row in r.robustness:
        state = {True: "stable", False: "UNSTABLE", None: f"no trim ({row.get('message', '')})"}[row["stable"]]
        decay = "" if row["slowest_decay_1_s"] is None else f", slowest decay {row['slowest_decay_1_s']:.3f} 1/s"
        lines.append(f"at {row['payload_kg']:g} kg: {state}{decay}")
    lines.append(f"Bode error (<= 10 rad/s) truncation {r.bode_error['truncate']:.2%}, residualisation "
                 f"{r.bode_error['matchdc']:.2%}; wrote {', '.join(r.files)} to {out}")
    return "\n".join(lines)


def cmd_design(args) -> int:
    r = design_hinf(args.model, args.spec, payload_kg=args.payload_kg, n_modes=args.n_modes,
                    checks=not args.no_checks, out=args.out)
    print_report(r, args.json, _design_summary(r, args.out))
    return 0


def cmd_contributions(args) -> int:
    _announce_design(args)
    r = closed_loop_contributions(args.model, controller=args.controller, u_g_m_s=args.u_g_m_s,
                                  t_g_s=args.t_g_s, t_end=args.t_end, step=args.step, rows=args.rows,
                                  top=args.top, payload_kg=args.payload_kg, n_modes=args.n_modes, spec=args.spec,
                                  out=args.out, reading=args.reading, window_s=args.window_s)
    lines = [f"{r.status}; {r.n_modes} modes; averaged over [0, {r.window_s:g}] s; largest energy changes "
             "(r.m.s., J):"]
    for row in sorted(r.energy, key=lambda row: -row["q1_rms_J"])[:5]:
        q2 = "-" if row["q2_rms_J"] is None else f"{row['q2_rms_J']:.3g}"
        lines.append(f"  mode {row['mode']:3d} {row['type']:16s} q1 {row['q1_rms_J']:.3g}  q2 {q2}")
    lines.append(f"wrote {', '.join(r.files)} to {args.out}")
    print_report(r, args.json, "\n".join(lines))
    return exit_status(r.status, r.success)


def cmd_gust_response(args) -> int:
    _announce_design(args)
    r = closed_loop_gust_responses(args.model, controller=args.controller, u_g_m_s=args.u_g_m_s, t_g_s=args.t_g_s,
                                   t_end=args.t_end, step=args.step, states=args.states,
                                   payload_kg=args.payload_kg, n_modes=args.n_modes, spec=args.spec, out=args.out)
    lines = []
    for case in r.cases:
        worst = max(case["nonlinearity"], key=case["nonlinearity"].get)
        lines.append(f"u_g {case['u_g_m_s']:g} m/s: {case['status']}; largest departure from the linear loop "
                     f"{case['nonlinearity'][worst]:.1%} ({worst})")
    lines.append(f"wrote {', '.join(r.files)} to {args.out}")
    print_report(r, args.json, "\n".join(lines))
    return exit_status(r.cases[-1]["status"] if r.cases else "completed", r.success)


def cmd_gust_boundary(args) -> int:
    if args.controller is None:
        note(f"a worker designs the H-infinity controller into {Path(args.out) / 'controller.npz'} "
             "(reuse it with --controller)")

    def report(case):
        if not args.json:
            print(f"  u_g {case.u_g_m_s:6.3g} m/s  t_g {case.t_g_s:6.3g} s  {case.outcome:9s} {case.status}",
                  flush=True)

    limits = None
    if args.flap_limit_deg is not None or args.flap_rate_limit_deg_s is not None:
        from flexase.dynamics.actuators import ActuatorLimits
        from flexase.model import load_model

        limits = ActuatorLimits.uniform([g.name for g in load_model(args.model).control_groups],
                                        deflection_deg=args.flap_limit_deg, rate_deg_s=args.flap_rate_limit_deg_s)
    r = gust_boundary(args.model, controller=args.controller, u_g_m_s=args.u_g_m_s, t_g_s=args.t_g_s, t_end=args.t_end,
                      step=args.step, attitude_limit_deg=args.attitude_limit_deg,
                      settle_fraction=args.settle_fraction, workers=args.workers, payload_kg=args.payload_kg,
                      n_modes=args.n_modes, spec=args.spec, limits=limits, out=args.out, on_case=report)
    counts = {o: sum(c.outcome == o for c in r.cases) for o in OUTCOMES}
    print_report(r, args.json, f"{counts}; wrote {', '.join(r.files)} to {args.out}")
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("design", help="H-infinity design at the trim from a design file: controller file, "
                                      "closed-loop checks, Fig. 11-13")
    aircraft_arguments(p, out="out/design")
    spec_argument(p)
    p.add_argument("--no-checks", action="store_true",
                   help="skip the nonlinear design-gust run and the other payloads of the design file's [checks]")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("contributions",
                       help="modal energy and nonlinear-coupling contributions of a closed-loop DARPA gust "
                            "response (Tables 4-5)")
    closed_loop_arguments(p, t_end=20.0, out="out/contributions")
    renamed_option(p, "contributions", "--u-g-m-s", type=finite_float, default=2.0,
                   help="DARPA gust strength u_g [m/s]")
    renamed_option(p, "contributions", "--t-g-s", type=finite_float, default=1.0, help="DARPA gust duration t_g [s]")
    p.add_argument("--rows", nargs="+", default=None,
                   help="rates to analyse, e.g. q1_2 q1_3 q1_7 q2_7 (default: the 3 most energetic q1 "
                        "and the most energetic q2)")
    p.add_argument("--top", type=positive_int, default=7,
                   help="list the pairs among the K largest of each rate in Table 5")
    p.add_argument("--reading", choices=READINGS, default="deviation",
                   help="Table 5's contribution of a pair: products of the deviations from the trim (the "
                        "linearisation's remainder), of the full amplitudes (trim included), or the change of "
                        "the full product from the trim (docs/paper.md)")
    p.add_argument("--window-s", type=positive_float, default=None,
                   help="average Tables 4-5 over [0, WINDOW] s of the run (default: the whole run)")
    p.set_defaults(func=cmd_contributions)

    p = sub.add_parser("gust-response",
                       help="closed-loop DARPA gust responses per unit strength vs the linear loop (Fig. 14-17, 20)")
    closed_loop_arguments(p, t_end=20.0, out="out/gust_response")
    renamed_option(p, "gust-response", "--u-g-m-s", type=finite_float, nargs="+", default=[0.2, 1.0, 2.0],
                   help="gust strengths u_g [m/s]")
    renamed_option(p, "gust-response", "--t-g-s", type=finite_float, default=1.0, help="DARPA gust duration t_g [s]")
    p.add_argument("--states", nargs="*", default=None,
                   help="modal amplitudes to plot, e.g. q1_2 q2_7 (default: forward rigid-body mode and "
                        "the first elastic mode's q2)")
    p.set_defaults(func=cmd_gust_response)

    p = sub.add_parser("gust-boundary",
                       help="closed-loop DARPA gusts over strength and duration: returned or diverged (Fig. 19)")
    closed_loop_arguments(p, t_end=40.0, out="out/gust_boundary")
    renamed_option(p, "gust-boundary", "--u-g-m-s", type=finite_float, nargs="+", default=[0.5, 1.0, 2.0, 4.0, 6.0],
                   help="gust strengths u_g [m/s]")
    renamed_option(p, "gust-boundary", "--t-g-s", type=finite_float, nargs="+", default=[1.0, 2.0, 5.0, 10.0],
                   help="gust durations t_g [s]")
    p.add_argument("--attitude-limit-deg", type=finite_float, default=45.0,
                   help="attitude change from the trim that counts as divergence [deg]")
    p.add_argument("--settle-fraction", type=finite_float, default=0.2,
                   help="returned: every measurement's deviation over the last 20%% of the run below this "
                        "fraction of its peak")
    p.add_argument("--workers", type=positive_int, default=1, help="worker processes (a local Dask cluster)")
    p.add_argument("--flap-limit-deg", type=positive_float, default=None,
                   help="deflection limit of every control group [deg] (default: none)")
    p.add_argument("--flap-rate-limit-deg-s", type=positive_float, default=None,
                   help="rate limit of every control group [deg/s] (default: none)")
    p.set_defaults(func=cmd_gust_boundary)
