"""H-infinity design files: the mixed-sensitivity problem of the paper's Sec. III.B as data.

A design file (TOML, ``models/*_hinf.toml``) names the measurements the controller reads,
the control inputs it drives and the disturbance channels it is designed against, and gives
each channel its weight of eq. 43: ``W_s`` (performance) and ``W_m`` (noise) per
measurement, ``W_u`` per control, ``W_d`` per disturbance, and optionally ``W_c`` on a
weighted sum of controls (a combination).  :func:`load_design_spec` reads
and validates it; every problem raises one :class:`flexase.errors.DesignSpecError` naming
the file, the key and the reason.  The keys are documented in docs/design-files.md.

A weight is a constant (a number) or a first-order shape raised to an order::

    { dc_gain = a, hf_gain = b, corner_rad_s = w, order = n }
    W(s) = ((b^(1/n) s / w + a^(1/n)) / (s / w + 1))^n

so ``|W(0)| = a``, ``|W(inf)| = b`` and every pole is at ``-w``: a low-pass weight has
``a > b``, a high-pass one ``a < b``.  Gains are per unit of the signal as the FMUs exchange
it (flaps in deg, thrust in N, velocities in m/s, moments in N m, rotations in rad, gusts in
m/s): ``W_s`` and ``W_u`` in 1/unit, ``W_m`` and ``W_d`` in units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from flexase.errors import DesignSpecError
from flexase.model import values as val
from flexase.model.source import read_document
from flexase.model.values import Invalid
from flexase.params import GUST_SHAPES  # the gust shapes a disturbance channel can name

__all__ = ["CONTROL_SUFFIXES", "GUST_SHAPES", "REDUCTION_SCALINGS", "Combination", "Control", "DesignChecks",
           "DesignGust",
           "DesignSpec", "Disturbance", "MeasurementWeights", "Weight", "default_spec_path", "load_design_spec"]

REDUCTION_SCALINGS = ("weights", "none")
"""How the channels are scaled for the balanced reduction: by their weights, or not at all."""
CONTROL_SUFFIXES = ("_deg", "_N")
"""A control is named ``<control group>_deg`` or ``<engine group>_N`` (the FMU input names)."""
SPEC_SUFFIX = "_hinf.toml"

_TABLES = {
    "": ((), ("design", "checks", "measurement", "control", "combination", "disturbance")),
    "design": (("order",), ("name", "description", "band_rad_s", "reduction_scaling", "gamma_margin",
                            "decay_rate_1_s")),
    "checks": ((), ("design_gust", "robustness_payloads_kg")),
    "design_gust": ((), ("u_g_m_s", "t_g_s", "t_end_s", "step_s")),
    "measurement": (("name", "performance", "noise"), ()),
    "control": (("name", "weight"), ()),
    "combination": (("name", "controls", "weight"), ()),
    "disturbance": (("weight",), ("gust", "control")),
    "weight": (("dc_gain", "hf_gain", "corner_rad_s"), ("order",)),
}


@dataclass(frozen=True)
class Weight:
    """A weighting transfer function (see the module docstring).

    ``dc_gain`` and ``hf_gain`` (>= 0) are its gains at zero and infinite frequency,
    ``corner_rad_s`` its pole [rad/s] and ``order`` the power of the first-order shape;
    a constant has ``dc_gain == hf_gain`` and no dynamics.
    """

    dc_gain: float
    hf_gain: float
    corner_rad_s: float = math.inf
    order: int = 1

    @property
    def constant(self) -> bool:
        return self.dc_gain == self.hf_gain

    @property
    def peak(self) -> float:
        """Largest gain over frequency."""
        return max(self.dc_gain, self.hf_gain)

    @property
    def floor(self) -> float:
        """Smallest gain over frequency."""
        return min(self.dc_gain, self.hf_gain)

    def statespace(self, factor: float = 1.0):
        """The weight times ``factor`` (a unit conversion) as a SISO ``control.StateSpace``."""
        import control

        if self.constant:
            return control.ss([], [], [], [[factor * self.dc_gain]])
        n = self.order
        s = control.tf("s")
        stage = (self.hf_gain ** (1.0 / n) * s / self.corner_rad_s + self.dc_gain ** (1.0 / n)) \
            / (s / self.corner_rad_s + 1.0)
        return control.ss(factor * stage ** n)


@dataclass(frozen=True)
class MeasurementWeights:
    """A measurement the controller reads (a ``[[measurement]]`` of the model): its
    performance weight ``W_s`` [1/unit] and its noise weight ``W_m`` [unit]."""

    name: str
    performance: Weight
    noise: Weight


@dataclass(frozen=True)
class Control:
    """A control input the controller drives, ``<group>_deg`` or ``<group>_N``, and its
    weight ``W_u`` [1/deg or 1/N]."""

    name: str
    weight: Weight


@dataclass(frozen=True)
class Combination:
    """A weighted sum of controls, ``sum(coefficients[i] * controls[i])``, and its weight
    ``W_c`` [1/deg or 1/N, the unit of the controls and of ``name``]: a performance output
    on, say, the outboard flap (symmetric + differential) rather than on each flap."""

    name: str
    controls: tuple
    coefficients: tuple
    weight: Weight


@dataclass(frozen=True)
class Disturbance:
    """A disturbance channel and its weight ``W_d``: a gust of spatial shape ``gust``
    [m/s], or a disturbance added to the control input ``control`` [deg or N] (an actuator
    error: it makes the loop tolerate changes of the control effectiveness)."""

    weight: Weight
    gust: str | None = None
    control: str | None = None

    @property
    def label(self) -> str:
        return f"gust {self.gust}" if self.gust is not None else f"input {self.control}"


@dataclass(frozen=True)
class DesignGust:
    """The nonlinear closed-loop check: a DARPA gust (eq. 45) of strength ``u_g_m_s`` [m/s]
    and duration ``t_g_s`` [s], simulated over ``t_end_s`` with step ``step_s`` [s]."""

    u_g_m_s: float = 5.0
    t_g_s: float = 1.0
    t_end_s: float = 20.0
    step_s: float = 0.02


@dataclass(frozen=True)
class DesignChecks:
    """What ``flexase design`` measures on the designed loop besides its poles: the design
    gust and the payloads [kg] the design is evaluated at (robustness)."""

    design_gust: DesignGust = DesignGust()
    robustness_payloads_kg: tuple = ()


@dataclass(frozen=True)
class DesignSpec:
    """A validated design file.

    Attributes
    ----------
    path : str
    name, description : str
    order : int
        States of the balanced reduction of the design model.
    band_rad_s : float
        Before balancing, the design model keeps only its poles of modulus below this
        [rad/s] (spectral projection; ``inf`` keeps all).
    reduction_scaling : {"weights", "none"}
        Balance with every channel scaled by its weight (outputs by the peak of W_s,
        controls by 1 / W_u(0), gusts by the peak of W_d), or unscaled (SI, rad).
    gamma_margin : float
        The central controller is synthesised at ``(1 + gamma_margin) gamma_opt``.
    decay_rate_1_s : float
        The synthesis is made on the generalised plant shifted by this rate [1/s] and the
        controller shifted back, so the reduced closed loop decays at least this fast.
    measurements, controls, disturbances : tuple
    checks : DesignChecks
    combinations : tuple
        The :class:`Combination` outputs (none by default).
    """

    path: str
    name: str
    description: str
    order: int
    band_rad_s: float
    reduction_scaling: str
    gamma_margin: float
    decay_rate_1_s: float
    measurements: tuple
    controls: tuple
    disturbances: tuple
    checks: DesignChecks
    combinations: tuple = ()

    @property
    def gusts(self) -> tuple:
        """The gust disturbances, in file order."""
        return tuple(d for d in self.disturbances if d.gust is not None)

    def error(self, where: str, reason: str) -> DesignSpecError:
        """A :class:`DesignSpecError` about this file (for checks against a model)."""
        return DesignSpecError(self.path, where, reason)


def default_spec_path(model_path) -> Path:
    """The design file of a model file: ``<model stem>_hinf.toml`` beside it."""
    path = Path(model_path)
    return path.with_name(path.stem + SPEC_SUFFIX)


def load_design_spec(path: str | PathLike) -> DesignSpec:
    """Read and validate a design file.

    Raises
    ------
    DesignSpecError
        An unreadable file, a TOML syntax error, an unknown, missing, mistyped or
        out-of-range key, a duplicate name, or weights the synthesis cannot use.
    """
    path_str = str(path)
    raw = read_document(path, DesignSpecError)
    try:
        return _read_spec(raw, path_str)
    except Invalid as exc:
        raise DesignSpecError(path_str, exc.where, exc.reason) from None


def _checked(value, where: str, kind: str) -> dict:
    required, optional = _TABLES[kind]
    return val.table(value, where, required, optional)


def _read_spec(raw: dict, path: str) -> DesignSpec:
    _checked(raw, "", "")
    for key in ("design", "measurement", "control", "disturbance"):
        if key not in raw:
            raise Invalid(key, f"missing required {'table' if key == 'design' else 'array of tables'} '{key}'")
    head = _checked(raw["design"], "design", "design")
    order = val.integer(head["order"], "design.order", minimum=2)
    band = val.number(head.get("band_rad_s", math.inf), "design.band_rad_s", minimum=0.0, exclusive=True,
                      allow_inf=True)
    scaling = val.choice(head.get("reduction_scaling", "weights"), "design.reduction_scaling", REDUCTION_SCALINGS)
    margin = val.number(head.get("gamma_margin", 0.1), "design.gamma_margin", minimum=0.0, exclusive=True)
    decay = val.number(head.get("decay_rate_1_s", 0.0), "design.decay_rate_1_s", minimum=0.0)
    measurements = _read_measurements(raw["measurement"], decay)
    controls = _read_controls(raw["control"], decay)
    combinations = _read_combinations(raw.get("combination", []), decay, [c.name for c in controls])
    disturbances = _read_disturbances(raw["disturbance"], decay, {c.name for c in controls})
    return DesignSpec(path=path, name=val.string(head.get("name", Path(path).stem), "design.name"),
                      description=val.string(head.get("description", ""), "design.description"),
                      order=order, band_rad_s=band, reduction_scaling=scaling, gamma_margin=margin,
                      decay_rate_1_s=decay,
                      measurements=measurements, controls=controls, disturbances=disturbances,
                      checks=_read_checks(raw.get("checks", {})), combinations=combinations)


def _read_weight(value, where: str, decay: float, *, biproper: bool = False) -> Weight:
    """A weight: a number (constant) or a shape table; ``biproper``: its gain at high
    frequency must not vanish (the synthesis needs full-rank feed-through on W_u and W_m)."""
    if isinstance(value, dict):
        _checked(value, where, "weight")
        dc = val.number(value["dc_gain"], val.at(where, "dc_gain"), minimum=0.0)
        hf = val.number(value["hf_gain"], val.at(where, "hf_gain"), minimum=0.0)
        corner = val.number(value["corner_rad_s"], val.at(where, "corner_rad_s"), minimum=0.0, exclusive=True)
        order = val.integer(value.get("order", 1), val.at(where, "order"), minimum=1)
        if dc == hf == 0.0:
            raise Invalid(where, "dc_gain and hf_gain are both 0: the weight would remove the channel")
        if dc != hf and corner <= decay:
            raise Invalid(val.at(where, "corner_rad_s"),
                          f"must exceed design.decay_rate_1_s = {decay:g} (got {corner:g}): the synthesis shifts "
                          "every pole by that rate, and the weight's pole must stay stable")
        weight = Weight(dc, hf, corner, order)
    else:
        gain = val.number(value, where, minimum=0.0, exclusive=True)
        weight = Weight(gain, gain)
    if biproper and weight.hf_gain == 0.0:
        raise Invalid(val.at(where, "hf_gain"), "must be positive: the synthesis needs this weight's "
                                                "feed-through (a well-posed problem, paper eq. 43)")
    return weight


def _unique(names: dict, name: str, where: str, kind: str) -> None:
    try:
        val.check_unique(names, name, where, kind)
    except Invalid as exc:
        raise Invalid(f"{where}.name", exc.reason) from None


def _read_measurements(value, decay: float) -> tuple:
    out, seen = [], {}
    for i, t in enumerate(val.tables(value, "measurement", nonempty=True)):
        w = f"measurement[{i}]"
        _checked(t, w, "measurement")
        name = val.name(t["name"], f"{w}.name")
        _unique(seen, name, w, "measurement")
        performance = _read_weight(t["performance"], f"{w}.performance", decay)
        if performance.peak == 0.0:
            raise Invalid(f"{w}.performance", "must not vanish at every frequency")
        out.append(MeasurementWeights(name, performance,
                                      _read_weight(t["noise"], f"{w}.noise", decay, biproper=True)))
    return tuple(out)


def _read_controls(value, decay: float) -> tuple:
    out, seen = [], {}
    for i, t in enumerate(val.tables(value, "control", nonempty=True)):
        w = f"control[{i}]"
        _checked(t, w, "control")
        name = _control_name(t["name"], f"{w}.name")
        _unique(seen, name, w, "control")
        weight = _read_weight(t["weight"], f"{w}.weight", decay, biproper=True)
        if weight.dc_gain == 0.0:
            raise Invalid(f"{w}.weight.dc_gain", "must be positive: it is 1 / the allowed excursion of the control")
        out.append(Control(name, weight))
    return tuple(out)


def _control_name(value, where: str) -> str:
    name = val.name(value, where)
    if not name.endswith(CONTROL_SUFFIXES) or name in CONTROL_SUFFIXES:
        raise Invalid(where, f"'{name}' must be '<control group>_deg' or '<engine group>_N'")
    return name


def _read_combinations(value, decay: float, controls: list) -> tuple:
    out, seen = [], {}
    for i, t in enumerate(val.tables(value, "combination")):
        w = f"combination[{i}]"
        _checked(t, w, "combination")
        name = _control_name(t["name"], f"{w}.name")
        _unique(seen, name, w, "combination")
        if name in controls:
            raise Invalid(f"{w}.name", f"'{name}' is a control of this file: a combination needs a name of its own")
        terms = t["controls"]
        if not isinstance(terms, dict) or not terms:
            raise Invalid(f"{w}.controls", f"expected a table {{control = coefficient, ...}}, got {val.kind(terms)}")
        unit = "_N" if name.endswith("_N") else "_deg"
        names, coefficients = [], []
        for control, k in terms.items():
            where = val.at(f"{w}.controls", control)
            val.lookup(control, where, controls, "control of this file")
            if not control.endswith(unit):
                raise Invalid(where, f"is not in {unit[1:]}, the unit of '{name}': a sum needs one unit")
            names.append(control)
            coefficients.append(val.number(k, where))
        if not any(coefficients):
            raise Invalid(f"{w}.controls", "every coefficient is 0: the combination would be no output")
        weight = _read_weight(t["weight"], f"{w}.weight", decay)
        if weight.peak == 0.0:
            raise Invalid(f"{w}.weight", "must not vanish at every frequency")
        out.append(Combination(name, tuple(names), tuple(coefficients), weight))
    return tuple(out)


def _read_disturbances(value, decay: float, controls: set) -> tuple:
    out, seen = [], {}
    for i, t in enumerate(val.tables(value, "disturbance", nonempty=True)):
        w = f"disturbance[{i}]"
        _checked(t, w, "disturbance")
        if ("gust" in t) == ("control" in t):
            raise Invalid(w, "give exactly one of 'gust' (a gust shape) and 'control' (a control input)")
        weight = _read_weight(t["weight"], f"{w}.weight", decay)
        if "gust" in t:
            gust = val.choice(t["gust"], f"{w}.gust", GUST_SHAPES)
            _unique(seen, f"gust {gust}", w, "disturbance")
            out.append(Disturbance(weight, gust=gust))
        else:
            control = val.lookup(t["control"], f"{w}.control", sorted(controls), "control of this file")
            _unique(seen, f"input {control}", w, "disturbance")
            out.append(Disturbance(weight, control=control))
    if not any(d.gust is not None for d in out):
        raise Invalid("disturbance", "needs at least one gust channel (the design gusts)")
    return tuple(out)


def _read_checks(value) -> DesignChecks:
    t = _checked(value, "checks", "checks")
    gust = DesignGust()
    if "design_gust" in t:
        g = _checked(t["design_gust"], "checks.design_gust", "design_gust")
        w = "checks.design_gust"
        t_g = val.number(g.get("t_g_s", gust.t_g_s), f"{w}.t_g_s", minimum=0.0, exclusive=True)
        t_end = val.number(g.get("t_end_s", gust.t_end_s), f"{w}.t_end_s", minimum=t_g, exclusive=True)
        step = val.number(g.get("step_s", gust.step_s), f"{w}.step_s", minimum=0.0, exclusive=True)
        if step > t_g:
            raise Invalid(f"{w}.step_s", f"must not exceed t_g_s = {t_g:g} (got {step:g}): the gust must be resolved")
        gust = DesignGust(val.number(g.get("u_g_m_s", gust.u_g_m_s), f"{w}.u_g_m_s"), t_g, t_end, step)
    payloads = t.get("robustness_payloads_kg", [])
    if not isinstance(payloads, list):
        raise Invalid("checks.robustness_payloads_kg", f"expected an array of numbers, got {val.kind(payloads)}")
    masses = tuple(val.number(p, f"checks.robustness_payloads_kg[{i}]", minimum=0.0) for i, p in enumerate(payloads))
    return DesignChecks(gust, masses)
