"""The paper's numbers and captions, typed in once (Wang, Wynn & Palacios, *A Nonlinear
Modal Aeroservoelastic Analysis Framework for Flexible Aircraft*).

:data:`PAPER` maps a result id to what the paper gives for it: a :class:`PaperValue`
(the value, where in the paper it comes from, how it is compared) or, where the paper
shows only a curve or a picture, :data:`NO_NUMBER`.  :data:`CAPTIONS` holds the paper's
caption of each figure and table a result belongs to; :data:`WHY` one sentence per
result on why flexase is off, as far as it is known (shown only when it is off).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CAPTIONS", "NO_NUMBER", "PAPER", "PaperValue", "WHY", "WHY_MISSING"]

NO_NUMBER = "no number in the paper"


@dataclass(frozen=True)
class PaperValue:
    """One published value and how flexase's is judged against it.

    Attributes
    ----------
    value : float, str, bool or tuple
        The paper's value (SI units, degrees where the result id says ``deg``).
    where : str
        Where the paper gives it (section, table, figure or its text).
    kind : str
        ``rel`` (relative error), ``abs`` (absolute error), ``factor`` (ratio, for
        energies spanning decades), ``max`` (the paper gives an upper bound), ``min`` (a
        lower bound) or ``equal`` (a label, a flag or a sequence).
    tolerance : float
        ``matches`` within it; ``close`` within 3x (``rel``, ``abs``, ``max``, ``min``),
        within its square (``factor``) or on 3/4 of a sequence's entries (``equal``).
    """

    value: object
    where: str
    kind: str = "rel"
    tolerance: float = 0.0


def _t4(value: float) -> PaperValue:
    return PaperValue(value, "Table 4 (u_g = 2 m/s, t_g = 1 s)", "factor", 2.0)


def _t5(value: float) -> PaperValue:
    return PaperValue(value, "Table 5 (u_g = 2 m/s, t_g = 1 s)", "factor", 2.0)


# Table 4's symmetric mode types, modes 7-20: O out-of-plane bending, I (coupled) in-plane.
TABLE4_TYPES = ("O", "I", "O", "I", "O", "I", "O", "I", "I", "O", "I", "I", "O", "I")

PAPER = {
    # IV.A, Goland wing
    "goland_flutter_speed_m_s": PaperValue(139.0, "Table 2, 'Current' row", "rel", 0.01),
    "goland_flutter_frequency_rad_s": PaperValue(70.0, "Table 2, 'Current' row", "rel", 0.01),
    "goland_frequencies_hz": NO_NUMBER,
    # IV.B.1, the flying wing's modes
    "first_four_modes": PaperValue(("S out-of-plane", "A out-of-plane", "S in-plane", "A in-plane"),
                                   "Fig. 4 caption", "equal"),
    "symmetric_mode_types": PaperValue(TABLE4_TYPES, "Table 4, 'Mode Type' of modes 7-20", "equal"),
    # IV.B.2-3, trim and stability over payload (Fig. 5 shows Patil's curve, digitised)
    "trim_alpha_deg_0kg": PaperValue(3.07, "Fig. 5 (Patil's curve, as digitised)", "abs", 0.1),
    "trim_flap_deg_0kg": PaperValue(5.96, "Fig. 5 (Patil's curve, as digitised)", "abs", 0.1),
    "trim_alpha_deg_227kg": PaperValue(4.92, "Fig. 5 (Patil's curve, as digitised)", "abs", 0.1),
    "trim_flap_deg_227kg": PaperValue(0.44, "Fig. 5 (Patil's curve, as digitised)", "abs", 0.1),
    "trim_thrust_per_engine_N_227kg": PaperValue(37.0, "Fig. 5 (Patil's thrust, about 37 N)", "rel", 0.05),
    "trim_tip_deflection_m_227kg": NO_NUMBER,
    "phugoid_boundary_fraction": PaperValue(0.51, "Sec. IV.B.3 text ('after 51% payload')", "rel", 0.05),
    "rigid_phugoid_stable": PaperValue(True, "Sec. IV.B.3 text ('in the rigid airframe ... always stable')",
                                       "equal"),
    # IV.B.4, open-loop flap pulse at full payload
    "open_loop_valid_time_s": PaperValue(20.0, "Sec. IV.B.4 text ('large angles of attack after 20 seconds')",
                                         "min", 0.0),
    "open_loop_max_pitch_deg": NO_NUMBER,
    # IV.C, the design
    "full_order_states": PaperValue(1566, "Sec. IV.C text ('the 1566-state linearised system')", "rel", 0.0),
    "reduced_order_states": PaperValue(20, "Sec. IV.C text, Fig. 12 caption ('20 states')", "rel", 0.0),
    "closed_loop_stable": PaperValue(True, "Sec. IV.C, Fig. 13 (the phugoid is stabilised)", "equal"),
    "reduction_bode_error_below_1_rad_s": NO_NUMBER,
    "design_gust_peak_flap_deg": PaperValue(10.0, "Sec. IV.C text ('close to ... +-10 degrees', 5 m/s gust)",
                                            "rel", 0.2),
    "design_gust_peak_differential_flap_deg": PaperValue(10.0, "Sec. IV.C text ('close to ... +-10 degrees')",
                                                         "rel", 0.2),
    # IV.D, closed-loop gusts
    "gusts_peak_thrust_change_N": PaperValue(1e-4, "Sec. IV.D text, Fig. 14-17 ('below 10^-4 N')", "max", 0.0),
    "gusts_peak_flap_deg": PaperValue(10.0, "Sec. IV.D text, Fig. 14-17 ('well within ... 10 deg')", "max", 0.0),
    "gusts_flap_correlation": PaperValue(-0.9, "Sec. IV.D text, Fig. 14-15 ('almost opposite inputs to "
                                         "simultaneous and differential flap'; read as a correlation of -0.9 "
                                         "or below at every t_g)", "max", 0.0),
    "gusts_all_return": PaperValue(True, "Sec. IV.D text, Fig. 14-17 (the controller stabilises every case)",
                                   "equal"),
    "gusts_nonlinearity_2_m_s": NO_NUMBER,
    "fig18_case_outcome": PaperValue("diverged", "Fig. 18 (u_g = 2 m/s, t_g = 5 s)", "equal"),
    "fig19_returned_cases": NO_NUMBER,
    "most_excited_states": PaperValue(("q1_2", "q2_7"), "Sec. IV.D text, Fig. 20", "equal"),
    "fig21_nonlinearity_2_m_s": NO_NUMBER,
    # Table 4, r.m.s. energy changes [J]
    "table4_q1_2_J": _t4(2.83e4), "table4_q1_3_J": _t4(3.51e2), "table4_q1_4_J": _t4(7.93e-1),
    "table4_q1_7_J": _t4(6.25e1), "table4_q2_7_J": _t4(2.12e3), "table4_q1_9_J": _t4(6.22e-1),
    "table4_q2_9_J": _t4(1.23), "table4_q1_11_J": _t4(2.55), "table4_q2_11_J": _t4(2.57e1),
    "table4_q1_14_J": _t4(4.83e-1), "table4_q2_14_J": _t4(3.79),
    # Table 4's in-plane modes 8 and 10 ("< 10^-6"; 13, 15, 17, 18 too)
    **{f"table4_{family}_{mode}_J": PaperValue(1e-6, "Table 4 (u_g = 2 m/s, t_g = 1 s: '< 10^-6')", "max", 0.0)
       for mode in (8, 10) for family in ("q1", "q2")},
    # Table 5, r.m.s. of the nonlinear couplings' contribution to each rate
    "table5_q1_2_q1_2*q1_2": _t5(147.6), "table5_q1_2_q1_3*q1_3": _t5(16.54),
    "table5_q1_3_q1_2*q1_3": _t5(805.18), "table5_q1_3_q1_2*q1_7": _t5(3.1275),
    "table5_q1_3_q2_7*q2_7": _t5(1.0261), "table5_q1_7_q1_2*q1_3": _t5(241.02),
    "table5_q1_7_q1_2*q1_7": _t5(11.32), "table5_q1_7_q2_7*q2_7": _t5(0.4456),
    "table5_q1_2_other": _t5(0.2136), "table5_q1_3_other": _t5(8.6127), "table5_q1_7_other": _t5(1.7427),
    "table5_q2_7_other": _t5(1.7922),
}
"""Result id -> :class:`PaperValue` or :data:`NO_NUMBER`."""

CAPTIONS = {
    "Table 2": "Flutter velocity and frequency for the Goland wing at rho = 1.02 kg/m^3.",
    "Fig. 4": "Field plots of local sectional velocity and sectional moment vectors for the first four "
              "structural modes of the 0-payload airframe. They correspond to (from above) symmetric "
              "out-of-plane bending, antisymmetric out-of-plane bending, symmetric in-plane bending and "
              "antisymmetric in-plane bending.",
    "Fig. 5": "Angle of attack, engine thrust and flap deflection at trim condition for payload varying from "
              "0 to 227 kg, compared against previous results by Su and Patil.",
    "Fig. 6": "Static deformation at trim condition compared to undeformed shape (bottom) for increasing "
              "payloads of (0, 20%, 40%, 60%, 80%, 100%), with the 100% configuration being on the top.",
    "Fig. 7": "Root locus of the phugoid mode of the flexible (left) and rigid (right) airframe computed with "
              "payloads varying from 0 to 100%, compared against previous results by Su and Patil.",
    "Fig. 9": "Dynamic open-loop response to the flap deflection of Figure 8.",
    "Fig. 10": "25-second flight of the flying wing after being subjected to the flap deflection of Figure 8.",
    "Fig. 11": "Hankel singular values in the linearised aeroelastic system (100% payload). Only the largest "
               "contributions are shown, while the pair of unstable states has been excluded.",
    "Fig. 12": "Bode plot of open-loop full- and reduced-order system with 20 states from symmetric flap input "
               "to change in angle of attack (100% payload case).",
    "Fig. 13": "Low-frequency poles in the flying-wing testcase, showing the poles in the full- and "
               "reduced-order system, both in open loop and in closed loop.",
    "Fig. 14-15": "Airframe responses and control actions for different DARPA gust durations at a maximum gust "
                  "strength of 0.2 m/s.",
    "Fig. 16-17": "Airframe responses and control actions for different DARPA gust strengths at a total gust "
                  "duration of 0.5 s. Normalised with gust strength u_g in m/s.",
    "Fig. 18-19": "Divergent response to a DARPA gust with maximum strength of 2 m/s and a duration of 5 s; "
                  "stability boundary in the nonlinear response to DARPA gusts of varying lengths t_g and "
                  "intensities u_g. Circle indicates eventual return to trim conditions whereas cross indicates "
                  "a divergent response.",
    "Fig. 20-21": "Time-series of the modal amplitudes of first bending strain mode q2_7 and forward rigid-body "
                  "velocity mode q1_2 (and of q2_11, q2_14, q2_19), normalised by u_g for u_g = 0.2 to 2 m/s "
                  "at t_g = 1 s.",
    "Table 4": "RMS energy contributions from each individual mode for u_g = 2 m/s and t_g = 1 s.",
    "Table 5": "RMS of contribution of nonlinear couplings to individual q-dot for the case of u_g = 2 m/s "
               "and t_g = 1 s.",
}
"""Figure or table -> the paper's caption (shortened where it runs on)."""

_TABLE4 = ("Off, reason unknown. The four dominant entries keep the paper's ranking, with either design "
           "(the shipped one gives nearly the same energies, so the controller is not the gap). Measured and "
           "rejected, 150 modes (docs/paper.md, 'Table 4: what was tried'): the averaging window 5-60 s (q1_2 "
           "/3.3 to /8, q2_7 /8.6 to /25), 100 or 200 modes (within 2%), an up-gust, the energy not relative to "
           "the trim (q1_2 2.6x above, q1_7 7.7x below) or of the deviation (10^2-10^3 below). A spanwise 1-cos "
           "of peak 1 instead of eq. 45's half cosine of peak 1/2 brings q1_2, q1_3 and q1_7 within 1.2-2.2x "
           "but leaves q2_7 5.8x low, and is not what eq. 45 prints.")
_IN_PLANE = ("Off, reason unknown. flexase's in-plane modes 8 and 10 have non-zero amplitudes at the deformed "
             "227 kg trim (q1_8 -0.36, q2_8 1.88, q2_10 -3.14, 150 modes) and respond linearly to the vertical "
             "gust through the deformed geometry (largest |q1_8 change| 0.38 at u_g = 0.2 m/s, 3.8 at 2 m/s); "
             "the paper's < 1e-6 J means no such response there.")
_TABLE5 = ("Off, reason unknown. In this (full) reading a term is dominated by its trim value (both designs give "
           "it within 1%). The q2_7*q2_7, q1_3*q1_3 and q1_2*q1_7 terms lie within 1.6x of the paper's; q1_2*q1_3 "
           "is 5.1x low in the rates of q1_3 and q1_7 alike (the ratio of the two is the paper's, 3.34), and "
           "q1_2*q1_2 23x low. flexase lists the lag terms q1_k*qa_m apart, each about equal to its q1_k*q1_m; "
           "the paper's H terms may hold both (still 2.6x low), not confirmed.")
_OTHER = ("A different definition: flexase's 'other' is what its listed columns leave (the 12 largest pairs of "
          "each rate and the paper's seven, gravity and the lag terms listed apart), not what the paper's "
          "seven columns leave; not comparable cell by cell.")
_DESIGN = ("The design file's weights are flexase's own (the paper's are not published in full): "
           "flying_wing_hinf_paper.toml is tuned to 9-10 deg, other design files need not be.")
WHY = {
    "trim_flap_deg_227kg": "On 150 modes flexase's flap sits 0.3-0.6 deg below Patil's at every payload, in the "
                           "rigid model too, which a nose-up moment of about 45 N m not given in Table 3 would "
                           "close (docs/paper.md); on fewer modes (--quick) the full-payload trim is unconverged.",
    "trim_flap_deg_0kg": "flexase's flap sits 0.3-0.6 deg below Patil's at every payload, in the rigid model "
                         "too, which a nose-up moment of about 45 N m not given in Table 3 would close.",
    "phugoid_boundary_fraction": "The boundary follows the flap offset of Fig. 5 and the mode count; a coarse "
                                 "payload grid (--quick) moves it by the interpolation.",
    "full_order_states": "flexase linearises the symmetric modes only (the controller acts on symmetric "
                         "motion); the paper's system also holds the antisymmetric modes and their lag states.",
    "reduced_order_states": "The design file sets the reduced order ([reduction]); the shipped file keeps 30 "
                            "states, the paper 20.",
    "design_gust_peak_flap_deg": _DESIGN,
    "design_gust_peak_differential_flap_deg": _DESIGN,
    "gusts_flap_correlation": "Opposite over every gust only with an outboard-flap weight ([[combination]] "
                              "of flying_wing_hinf_paper.toml, not stated in the paper); with diagonal control "
                              "weights alone the flaps are opposite over gusts of 2 s or less (docs/paper.md).",
    "gusts_peak_thrust_change_N": "Not known for certain: the thrust command follows the design file's "
                                  "weights on the thrust channels, and the paper's are not published in full.",
    "trim_alpha_deg_227kg": "The full-payload trim converges slowly with modes (alpha 4.55 deg at 56 modes, "
                            "4.97 at 150, docs/paper.md): fewer modes (--quick) sit lower.",
    "trim_thrust_per_engine_N_227kg": "The full-payload trim converges slowly with modes (docs/paper.md): fewer "
                                      "modes (--quick) sit further off.",
    "open_loop_valid_time_s": "The unstable phugoid diverges faster with fewer modes (--quick).",
    "fig18_case_outcome": "The boundary depends on the controller and the modes: the shipped design on 150 "
                          "modes diverges here (docs/paper.md), with the fewer modes of --quick it may return.",
}
for _key in PAPER:
    if _key.startswith("table4_"):
        WHY.setdefault(_key, _IN_PLANE if PAPER[_key].kind == "max" else _TABLE4)
    elif _key.startswith("table5_"):
        WHY.setdefault(_key, _OTHER if _key.endswith("_other") else _TABLE5)
"""Result id -> one sentence on why flexase is off, as far as it is known."""

WHY_MISSING = {
    "table5_": "flexase's term is zero in this rate (the coupling does not occur in flexase's tensors).",
    "": "flexase computed no value here (see the result's description).",
}
"""Result id prefix -> why flexase's value is missing (the longest matching prefix applies)."""
