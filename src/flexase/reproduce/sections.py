"""The paper's results, section by section, through flexase's public API.

Each section function takes the run's :class:`flexase.reproduce.run.ReproduceSettings`
and its output folder, writes its figures there and returns its result rows
(:func:`flexase.reproduce.rows.result_row`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import flexase
from flexase.reproduce.rows import result_row

__all__ = ["SECTIONS"]

WING, GOLAND = "flying_wing.toml", "goland.toml"
TABLE5_TOP = 12
"""Table 5 lists the pairs among the largest this many of each rate, and the paper's columns."""
TABLE5_READING = "full"
"""The reading of Table 5's terms (:data:`flexase.analyses.contributions.READINGS`): the
products of the full amplitudes, trim values included, the one whose magnitudes are the
paper's (docs/paper.md)."""


def goland(settings, out: Path) -> list[dict]:
    """Table 2: the Goland wing's flutter speed and frequency, and its first frequencies."""
    from flexase.io.plots import plot_vg

    model = settings.models / GOLAND
    report = flexase.flutter(model, n_modes=settings.flutter_modes)
    plot_vg(report.sweep, path=out / "goland_vg.png")
    freq = flexase.modes(model, n_modes=2).frequencies_hz
    fig = "goland_vg.png"
    return [
        result_row("goland_flutter_speed_m_s", f"Goland flutter speed, {report.n_modes} modes", "Table 2",
                   report.flutter_speed_m_s, "m/s", fig),
        result_row("goland_flutter_frequency_rad_s", "Goland flutter frequency", "Table 2",
                   report.flutter_frequency_rad_s, "rad/s", fig),
        result_row("goland_frequencies_hz", "Goland 1st bending / 1st torsion frequencies", "Table 2",
                   [round(f, 3) for f in freq], "Hz", fig)]


def _mode_classes(structure, payload_kg):
    """(symmetry S/A, O out-of-plane / I in-plane) of every elastic normal mode, ascending."""
    normal = structure.modes
    shapes = normal.shapes.reshape(-1, 6, normal.shapes.shape[1])
    classes = []
    for j in np.flatnonzero(~normal.rigid):
        in_plane = (shapes[:, 0, j] ** 2).sum() > (shapes[:, 2, j] ** 2).sum()
        classes.append(("S" if normal.symmetry[j] > 0 else "A", "I" if in_plane else "O"))
    return classes


def _plot_modes(report, classes, path: Path, count: int = 16) -> None:
    """The first ``count`` elastic frequencies of a modes report, marked by type."""
    import matplotlib.pyplot as plt

    omega = [w for w, kind in zip(report.frequencies_rad_s, report.mode_types) if not kind.startswith("rigid")]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    styles = {("S", "O"): ("o", "symmetric out-of-plane"), ("A", "O"): ("s", "antisymmetric out-of-plane"),
              ("S", "I"): ("^", "symmetric in-plane"), ("A", "I"): ("v", "antisymmetric in-plane")}
    for key, (marker, label) in styles.items():
        picked = [(i + 1, w) for i, (w, c) in enumerate(zip(omega[:count], classes)) if c == key]
        if picked:
            ax.plot(*zip(*picked), marker, label=label)
    ax.set(xlabel="elastic mode, in order of frequency", ylabel="frequency [rad/s]",
           title=f"{report.model}: elastic modes, 0 kg payload")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mode_sequence(settings, out: Path) -> list[dict]:
    """Fig. 4 and Table 4's mode types: the order of the flying wing's elastic modes."""
    model = settings.models / WING
    empty = flexase.modes(model, payload_kg=0.0, n_modes=60)
    full = flexase.modes(model, n_modes=80)
    first = [f"{s} {'in-plane' if t == 'I' else 'out-of-plane'}"
             for s, t in _mode_classes(empty.structure, 0.0)[:4]]
    symmetric = [t for s, t in _mode_classes(full.structure, None) if s == "S"][:14]
    _plot_modes(empty, _mode_classes(empty.structure, 0.0), out / "modes.png")
    return [
        result_row("first_four_modes", "first four elastic modes at 0 kg (symmetry, plane)", "Fig. 4", first,
                   "", "modes.png"),
        result_row("symmetric_mode_types", "types of symmetric elastic modes 7-20 at full payload "
                   "(O out-of-plane, I in-plane)", "Table 4", symmetric, "", "modes.png")]


def payload(settings, out: Path) -> list[dict]:
    """Fig. 5-7: trim and phugoid over payload, rigid and flexible."""
    from flexase.analyses.payload import payload_study

    report = payload_study(settings.models / WING, points=settings.payload_points, n_modes=settings.n_modes,
                           out=out)
    first, last = report.flexible[0].trim, report.flexible[-1].trim
    rigid_stable = report.rigid_boundary_kg is None
    fig5, fig6, fig7 = "trim_vs_payload.png", "trim_shapes.png", "root_locus.png"
    n = f"{report.n_modes} modes"
    return [
        result_row("trim_alpha_deg_0kg", f"trim angle of attack, 0 kg, {n}", "Fig. 5", first.alpha_deg, "deg", fig5),
        result_row("trim_flap_deg_0kg", "trim flap, 0 kg", "Fig. 5", first.flap_deg, "deg", fig5),
        result_row("trim_alpha_deg_227kg", "trim angle of attack, 227 kg", "Fig. 5", last.alpha_deg, "deg", fig5),
        result_row("trim_flap_deg_227kg", "trim flap, 227 kg", "Fig. 5", last.flap_deg, "deg", fig5),
        result_row("trim_thrust_per_engine_N_227kg", "trim thrust per engine, 227 kg", "Fig. 5",
                   float(last.thrust_per_engine_N), "N", fig5),
        result_row("trim_tip_deflection_m_227kg", "tip deflection at trim, 227 kg", "Fig. 6",
                   float(last.tip_deflection_m), "m", fig6),
        result_row("phugoid_boundary_fraction", f"flexible phugoid unstable above this payload fraction "
                   f"({settings.payload_points} payloads)", "Fig. 7", report.flexible_boundary_fraction, "", fig7),
        result_row("rigid_phugoid_stable", "rigid phugoid stable at every payload", "Fig. 7", rigid_stable, "", fig7)]


def open_loop(settings, out: Path) -> list[dict]:
    """Fig. 9-10: the open-loop response to a flap pulse at full payload."""
    run = flexase.simulate(settings.models / WING, t_end=25.0, n_modes=settings.n_modes, out=out)
    return [
        result_row("open_loop_valid_time_s", f"time in the range of validity after the flap pulse "
                   f"({run.status.split(':')[0]}), {run.n_modes} modes", "Fig. 9", run.t_end_s, "s", "response.png"),
        result_row("open_loop_max_pitch_deg", "largest pitch in the run", "Fig. 10", run.max_pitch_deg, "deg",
                   "snapshots.png")]


def design(settings, out: Path) -> list[dict]:
    """Fig. 11-13: the H-infinity design at full payload (the design file of the settings)."""
    report = flexase.design_hinf(settings.models / WING, settings.spec, n_modes=settings.n_modes, out=out)
    gust = report.design_gust or {}
    return [
        result_row("full_order_states", f"states of the full-order linear model, {report.n_modes} modes",
                   "Fig. 11", report.n_states_full, "", "hankel.png"),
        result_row("reduced_order_states", f"states of the reduced design model ({Path(report.spec).name})",
                   "Fig. 12", report.order, "", "bode.png"),
        result_row("reduction_bode_error_below_1_rad_s", "reduced flap-to-angle-of-attack error below 1 rad/s "
                   "(truncation), of the peak", "Fig. 12", report.bode_error_below_1_rad_s.get("truncate"), "",
                   "bode.png"),
        result_row("closed_loop_stable", "full-order closed loop stable", "Fig. 13", bool(report.stable), "",
                   "poles.png"),
        result_row("design_gust_peak_flap_deg", f"peak symmetric flap, design gust u_g = {gust.get('u_g_m_s')} m/s",
                   "Fig. 13", gust.get("peak_flap_deg"), "deg", "poles.png"),
        result_row("design_gust_peak_differential_flap_deg", "peak differential flap, design gust", "Fig. 13",
                   gust.get("peak_differential_flap_deg"), "deg", "poles.png")]


def _controller(out: Path) -> str:
    return str(out / "controller.npz")


def _thrust_and_flap(report) -> tuple[float, float]:
    """Largest thrust change [N] and flap [deg] over the cases of a gust-response report."""
    thrust = flap = 0.0
    for case in report.cases:
        for name, per_unit in case["peak_per_unit"].items():
            peak = abs(per_unit * case["u_g_m_s"])
            if name.startswith("thrust"):
                thrust = max(thrust, peak)
            elif name.startswith("flap"):
                flap = max(flap, peak)
    return thrust, flap


def _flap_correlation(report, t_g_s: float) -> float | None:
    """Pearson correlation of the symmetric and differential flap over 0 <= t <= t_g of the
    one case of a gust-response report (None without both flaps)."""
    from flexase.analyses.design_checks import flap_correlation

    names = list(report.channels)
    if not {"flap_symmetric_deg", "flap_differential_deg"} <= set(names):
        return None
    r = report.responses[0]
    return flap_correlation(r.t, r.per_unit[:, names.index("flap_symmetric_deg")],
                            r.per_unit[:, names.index("flap_differential_deg")], t_g_s)


def gust_responses(settings, out: Path) -> list[dict]:
    """Fig. 14-17: closed-loop DARPA gusts over duration (0.2 m/s) and strength (t_g = 0.5 s)."""
    from flexase.analyses.gust_response import closed_loop_gust_responses

    wing, controller = settings.models / WING, _controller(out.parent / "design")
    thrust = flap = 0.0
    returned = True
    nonlinear = None
    correlations = []
    for t_g in settings.durations_s:
        r = closed_loop_gust_responses(wing, controller=controller, u_g_m_s=(0.2,), t_g_s=t_g,
                                       n_modes=settings.n_modes, out=out / f"duration_{t_g:g}s")
        thrust, flap = map(max, zip((thrust, flap), _thrust_and_flap(r)))
        returned &= r.success
        correlations.append(_flap_correlation(r, t_g))
    r = closed_loop_gust_responses(wing, controller=controller, u_g_m_s=settings.strengths_m_s, t_g_s=0.5,
                                   n_modes=settings.n_modes, out=out / "strengths")
    thrust, flap = map(max, zip((thrust, flap), _thrust_and_flap(r)))
    returned &= r.success
    nonlinear = max(r.cases[-1]["nonlinearity"].values())
    fig = "strengths/gust_response.png"
    first = f"duration_{settings.durations_s[0]:g}s/gust_response.png"
    known = [c for c in correlations if c is not None]
    each = " / ".join("-" if c is None else f"{c:+.3f}" for c in correlations)
    durations = " / ".join(f"{t:g}" for t in settings.durations_s)
    return [
        result_row("gusts_flap_correlation", f"largest Pearson correlation of the symmetric and differential "
                   f"flap over the gust (0 <= t <= t_g), u_g = 0.2 m/s, t_g = {durations} s: {each}",
                   "Fig. 14-15", max(known) if len(known) == len(correlations) else None, "", first),
        result_row("gusts_peak_thrust_change_N", "largest thrust command over the gusts of Fig. 14-17",
                   "Fig. 14-15", thrust, "N", first),
        result_row("gusts_peak_flap_deg", "largest flap command over the gusts of Fig. 14-17", "Fig. 14-15",
                   flap, "deg", first),
        result_row("gusts_all_return", f"every run of Fig. 14-17 completes ({len(settings.durations_s) + 1} runs)",
                   "Fig. 16-17", bool(returned), "", fig),
        result_row("gusts_nonlinearity_2_m_s", f"largest departure from the linear loop at u_g = "
                   f"{settings.strengths_m_s[-1]:g} m/s, t_g = 0.5 s, of the channel's peak", "Fig. 16-17",
                   nonlinear, "", fig)]


def boundary(settings, out: Path, on_case=None) -> list[dict]:
    """Fig. 18-19: the gust stability boundary, a campaign (resumable in ``out``)."""
    from flexase.analyses.gust_boundary import gust_boundary

    report = gust_boundary(settings.models / WING, controller=_controller(out.parent / "design"),
                           u_g_m_s=settings.boundary_u_g_m_s, t_g_s=settings.boundary_t_g_s,
                           t_end=settings.boundary_t_end_s, workers=settings.workers, scheduler=settings.scheduler,
                           n_modes=settings.n_modes, out=out, on_case=on_case)
    fig18 = next((c.outcome for c in report.cases if c.u_g_m_s == 2.0 and c.t_g_s == 5.0), None)
    returned = sum(c.outcome == "returned" for c in report.cases)
    return [
        result_row("fig18_case_outcome", f"u_g = 2 m/s, t_g = 5 s, {report.n_modes} modes, {report.t_end_s:g} s",
                   "Fig. 18-19", fig18, "", "gust_boundary.png"),
        result_row("fig19_returned_cases", f"cases that return, of {len(report.cases)}", "Fig. 18-19", returned,
                   "", "gust_boundary.png")]


def contributions(settings, out: Path) -> list[dict]:
    """Fig. 20-21, Tables 4-5: modal amplitudes, energies and nonlinear couplings, u_g = 2 m/s, t_g = 1 s."""
    from flexase.analyses.contributions import closed_loop_contributions
    from flexase.analyses.gust_response import closed_loop_gust_responses

    wing, controller = settings.models / WING, _controller(out.parent / "design")
    fig21 = ["q2_11", "q2_14", "q2_19"]
    responses = closed_loop_gust_responses(wing, controller=controller, u_g_m_s=(0.2, 2.0), t_g_s=1.0,
                                           states=["q1_2", "q2_7", *fig21], n_modes=settings.n_modes,
                                           out=out / "fig20")
    paper_pairs = sorted({key.removeprefix("table5_")[5:] for key in _table_ids() if key.startswith("table5_")}
                         - {"other"})
    tables = closed_loop_contributions(wing, controller=controller, rows=["q1_2", "q1_3", "q1_7", "q2_7"],
                                       top=TABLE5_TOP, n_modes=settings.n_modes, out=out,
                                       reading=TABLE5_READING, pairs=paper_pairs)
    energy = {e["mode"]: e for e in tables.energy}
    q1 = max(energy.values(), key=lambda e: e["q1_rms_J"] or 0.0)["mode"]
    q2 = max(energy.values(), key=lambda e: e["q2_rms_J"] or 0.0)["mode"]
    strong = responses.cases[-1]["nonlinearity"]
    fig20 = "fig20/gust_response.png"
    rows = [
        result_row("most_excited_states", "the two most energetic states", "Fig. 20-21", [f"q1_{q1}", f"q2_{q2}"],
                   "", fig20),
        result_row("fig21_nonlinearity_2_m_s", "departure from the linear loop of q2_11 / q2_14 / q2_19 at "
                   "2 m/s, of the peak", "Fig. 20-21", [strong.get(name) for name in fig21], "", fig20)]
    for key in [k for k in _table_ids() if k.startswith("table4_")]:
        family, mode = key.removeprefix("table4_").removesuffix("_J").split("_")
        entry = energy.get(int(mode), {})
        rows.append(result_row(key, f"r.m.s. energy change of {family}_{mode}", "Table 4",
                               entry.get(f"{family}_rms_J"), "J", "modal_amplitudes.png"))
    table = tables.nonlinear
    for key in [k for k in _table_ids() if k.startswith("table5_")]:
        body = key.removeprefix("table5_")
        rate, column = body[:4], body[5:]
        i = table["rows"].index(rate)
        if column == "other":
            value = table["other_rms"][i]
        else:
            value = table["rms"][i][table["pairs"].index(column)] if column in table["pairs"] else None
        rows.append(result_row(key, f"r.m.s. of {column} in the rate of {rate} ({TABLE5_READING} reading)",
                               "Table 5",
                               None if value is None else float(value), "", "modal_amplitudes.png"))
    return rows


def _table_ids():
    from flexase.reproduce.paper import PAPER

    return list(PAPER)


SECTIONS = {"goland": goland, "modes": mode_sequence, "payload": payload, "open_loop": open_loop,
            "design": design, "gust_responses": gust_responses, "boundary": boundary,
            "contributions": contributions}
"""Section name -> function, in the order they run (the gust sections use ``design``'s controller)."""
