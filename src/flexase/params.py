"""The plant's parameters and the gust as values: one home for their names, units,
ranges and FMU codes.

* :class:`Gust` -- a gust: spatial shape (:data:`GUST_SHAPES`, FMU codes
  :data:`GUST_SHAPE_CODES`), time profile (:data:`GUST_KINDS`), strength ``u_g_m_s``,
  duration ``t_g_s`` and onset ``gust_start_s``.  ``None`` stands for "no gust shape"
  (FMU ``gust_shape = 0``): then the plant takes no gust at all.
* :class:`PlantParameters` -- what :class:`flexase.runtime.plant.AircraftPlant` is built
  from; :data:`PLANT_FIELDS` describes each field (name, unit, range, description), and
  :data:`FMU_PARAMETERS` the ``FlexibleAircraft`` FMU's parameters in the order of their
  value references -- the slave (``fmu_src/FlexibleAircraft.py``) registers its variables
  from it and docs/fmus.md's table is checked against it (``tests/test_params.py``).

The spellings here are the project's one spelling of each quantity (CLI options, API
keywords, JSON keys, FMU variables): ``u_g_m_s`` (eq. 45's ``u_g``), ``t_g_s`` (its
``t_g``), ``gust_start_s`` (the onset: not ``t_start_s``, which beside ``t_end_s`` would
read as the run's start).

This module imports only the standard library and :mod:`flexase.errors` (it sits on the
lowest floor: the FMU slave and the plant runtime import it).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from flexase.errors import InputError, PlantError

__all__ = ["DEFAULT_MAX_STEP_S", "FMU_PARAMETERS", "Field", "GUST_FIELDS", "GUST_KINDS", "GUST_SHAPES",
           "GUST_SHAPE_CODES", "Gust", "MODAL_BOUND", "NO_GUST_CODE", "PLANT_FIELDS", "PlantParameters",
           "START_AT_TRIM", "TURBULENCE_FIELDS", "DEFAULT_SCALE_LENGTH_M", "gust_from_code",
           "gust_from_parameters", "gust_shape_code"]

GUST_SHAPE_CODES = {"cosine": 1, "one_minus_cos": 2, "uniform": 3}
"""Spatial gust shapes (:class:`flexase.aero.gust.GustShape` constructors, centred on the
reference node) and their codes in the plant FMU's ``gust_shape`` parameter; ``"cosine"``
is eq. 45's."""
GUST_SHAPES = tuple(GUST_SHAPE_CODES)
"""The spatial gust shapes, in code order."""
NO_GUST_CODE = 0
"""``gust_shape`` code of "no gust shape" (:class:`Gust` ``None``)."""
GUST_KINDS = ("darpa", "one_minus_cosine", "von_karman")
"""Time profiles: ``"darpa"`` (eq. 45, duration ``t_g_s``), ``"one_minus_cosine"`` (a
discrete 1-cos gust of gradient length H met at airspeed V, ``t_g = 2 H / V``: the same
profile, :func:`flexase.aero.gust.one_minus_cosine_intensity`) and ``"von_karman"``
(continuous turbulence of r.m.s. ``sigma_m_s`` and scale length ``scale_length_m`` from
seeded white noise, a record of ``t_g_s``: :func:`flexase.aero.turbulence.turbulence_of`)."""
DEFAULT_SCALE_LENGTH_M = 762.0
"""Default von Karman scale length [m] (2500 ft, CS-25.341(b))."""
DEFAULT_MAX_STEP_S = 0.01
"""Default largest internal integration step of the plant [s]."""
MODAL_BOUND = 1e6
"""Default divergence bound of the plant on |q1|, |q2|, |qa|."""


@dataclass(frozen=True)
class Field:
    """One named quantity: its unit, range and description.

    Attributes
    ----------
    name : str
        The one spelling (API keyword, FMU variable, JSON key).
    unit : str
        SI unit (``""`` dimensionless).
    fmu_type : {"Real", "Integer", "Boolean"}
        Its FMI type.
    minimum, maximum : float or None
        Range (None: open); ``exclusive`` makes the minimum strict.
    exclusive : bool
    description : str
        One line (the FMU variable's description).
    fmu : bool
        A parameter of the ``FlexibleAircraft`` FMU.
    """

    name: str
    unit: str
    fmu_type: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    exclusive: bool = False
    fmu: bool = True

    def range_text(self) -> str:
        """The range in words (``"> 0"``, ``">= 0"``, ``""`` if open)."""
        if self.minimum is None:
            return "" if self.maximum is None else f"<= {self.maximum:g}"
        low = f"{'>' if self.exclusive else '>='} {self.minimum:g}"
        return low if self.maximum is None else f"{low}, <= {self.maximum:g}"


def _number(value, f: Field, error=InputError, maximum: float | None = None) -> float:
    """``value`` as a finite float within ``f``'s range; ``error`` naming ``f.name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise error(f"{f.name} = {value!r}: expected a number [{f.unit or '-'}], got {type(value).__name__}")
    x = float(value)
    if not math.isfinite(x):
        raise error(f"{f.name} = {value!r}: must be a finite number")
    high = f.maximum if maximum is None else maximum
    if f.minimum is not None and (x <= f.minimum if f.exclusive else x < f.minimum) \
            or high is not None and x > high:
        text = f.range_text() if maximum is None else Field(f.name, f.unit, f.fmu_type, "", f.minimum, high,
                                                             f.exclusive).range_text()
        raise error(f"{f.name} = {x:g} out of range: must be {text}")
    return x


def _integer(value, f: Field, error=InputError) -> int:
    """``value`` as an int (an integral float too) within ``f``'s minimum."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise error(f"{f.name} = {value!r} is not an integer")
    n = int(value)
    if f.minimum is not None and n < f.minimum:
        raise error(f"{f.name} = {n} out of range: must be {f.range_text()}")
    return n


# ------------------------------------------------------------------------------ gust
GUST_FIELDS = (
    Field("gust_shape", "", "Integer",
          "spatial gust shape: 0 none, 1 cosine (eq. 45), 2 one-minus-cosine, 3 uniform",
          minimum=NO_GUST_CODE, maximum=max(GUST_SHAPE_CODES.values())),
    Field("u_g_m_s", "m/s", "Real", "DARPA gust strength u_g (eq. 45; > 0 blows down, 0 = none)"),
    Field("t_g_s", "s", "Real", "DARPA gust duration t_g, > 0", minimum=0.0, exclusive=True),
    Field("gust_start_s", "s", "Real", "DARPA gust onset time"),
)
"""The gust's FMU parameters (``gust_shape`` code, strength, duration, onset)."""
TURBULENCE_FIELDS = (
    Field("sigma_m_s", "m/s", "Real", "von Karman turbulence r.m.s. vertical velocity (> 0: turbulence of "
          "duration t_g_s from gust_start_s instead of the DARPA gust; 0 = none)", minimum=0.0),
    Field("scale_length_m", "m", "Real", "von Karman turbulence scale length L, > 0", minimum=0.0, exclusive=True),
    Field("seed", "", "Integer", "seed of the von Karman turbulence's white noise, >= 0", minimum=0),
    Field("fade_in_s", "s", "Real", "half-cosine fade-in of the von Karman turbulence, >= 0", minimum=0.0),
)
"""The von Karman turbulence's FMU parameters (after ``max_step_s``: the earlier value
references stay as they were)."""
_GF = {f.name: f for f in (*GUST_FIELDS, *TURBULENCE_FIELDS)}
_GRADIENT_LENGTH = Field("gradient_length_m", "m", "Real", "gradient length H of a 1-cos gust, > 0",
                         minimum=0.0, exclusive=True, fmu=False)
_AIRSPEED = Field("airspeed_m_s", "m/s", "Real", "airspeed", minimum=0.0, exclusive=True, fmu=False)


def gust_shape_code(shape: str | None) -> int:
    """The FMU ``gust_shape`` code of a shape name (None: :data:`NO_GUST_CODE`).

    Raises
    ------
    InputError
        An unknown shape.
    """
    if shape is None:
        return NO_GUST_CODE
    try:
        return GUST_SHAPE_CODES[shape]
    except (KeyError, TypeError):
        raise InputError(f"gust_shape = {shape!r} out of range: one of {GUST_SHAPES} or None") from None


def gust_from_code(code, u_g_m_s=0.0, t_g_s=1.0, gust_start_s=0.0, error=InputError, *, sigma_m_s=0.0,
                   scale_length_m=DEFAULT_SCALE_LENGTH_M, seed=0, fade_in_s=0.0) -> "Gust | None":
    """The gust of the FMU parameter values (``gust_shape`` code 0: None); ``sigma_m_s > 0``
    makes it von Karman turbulence (:meth:`Gust.von_karman`, a record of ``t_g_s``).

    Raises
    ------
    InputError (or ``error``)
        A code outside :data:`GUST_SHAPE_CODES` or a value out of range (named); both a
        DARPA strength and a turbulence intensity.
    """
    shapes = {v: k for k, v in GUST_SHAPE_CODES.items()}
    code = _integer(code, _GF["gust_shape"], error)
    sigma = _number(sigma_m_s, _GF["sigma_m_s"], error)
    if code == NO_GUST_CODE:
        if _number(u_g_m_s, _GF["u_g_m_s"], error) != 0.0:
            raise error("u_g_m_s != 0 needs a gust_shape")
        if sigma != 0.0:
            raise error("sigma_m_s != 0 needs a gust_shape")
        return None
    if code not in shapes:
        raise error(f"gust_shape = {code} out of range: must be one of {[NO_GUST_CODE, *sorted(shapes)]}")
    try:
        if sigma > 0.0:
            if _number(u_g_m_s, _GF["u_g_m_s"], error) != 0.0:
                raise error(f"u_g_m_s = {u_g_m_s:g} and sigma_m_s = {sigma:g}: one gust kind at a time (a DARPA "
                            "gust, or turbulence with u_g_m_s = 0)")
            return Gust.von_karman(sigma, scale_length_m, _integer(seed, _GF["seed"], error), t_g_s,
                                   fade_in_s=fade_in_s, gust_start_s=gust_start_s, shape=shapes[code])
        return Gust(u_g_m_s=u_g_m_s, t_g_s=t_g_s, gust_start_s=gust_start_s, shape=shapes[code])
    except InputError as exc:
        raise error(str(exc)) from None


def gust_from_parameters(values: dict, error=InputError) -> "Gust | None":
    """:func:`gust_from_code` of the plant FMU's parameter values by name (:data:`GUST_FIELDS`
    and :data:`TURBULENCE_FIELDS`; absent turbulence fields: none)."""
    turbulence = {f.name: values[f.name] for f in TURBULENCE_FIELDS if f.name in values}
    return gust_from_code(values["gust_shape"], values["u_g_m_s"], values["t_g_s"], values["gust_start_s"],
                          error, **turbulence)


@dataclass(frozen=True)
class Gust:
    """A gust: ``v_g(r, t) = shape(r) * profile(t - gust_start_s)``.

    Attributes
    ----------
    u_g_m_s : float
        Strength u_g [m/s] (eq. 45; > 0 blows down; 0: no built-in gust, the shape still
        carries the plant's external gust input).
    t_g_s : float
        Duration t_g [s], > 0.
    gust_start_s : float
        Onset time [s].
    shape : {"cosine", "one_minus_cos", "uniform"}
        Spatial shape (:data:`GUST_SHAPES`).
    kind : {"darpa", "one_minus_cosine", "von_karman"}
        Time profile (:data:`GUST_KINDS`); a ``one_minus_cosine`` gust is built by
        :meth:`one_minus_cosine` from its gradient length, a ``von_karman`` one by
        :meth:`von_karman` (then ``t_g_s`` is the record's length and ``u_g_m_s`` is 0).
    gradient_length_m : float or None
        Gradient length H [m] of a ``one_minus_cosine`` gust (None for the others).
    sigma_m_s, scale_length_m, seed, fade_in_s : float, float, int, float or None
        Of a ``von_karman`` gust only (None for the others): r.m.s. vertical velocity
        [m/s] > 0, scale length L [m] > 0, white-noise seed >= 0, half-cosine fade-in [s].

    Raises
    ------
    flexase.errors.InputError
        A field of the wrong type or out of range (the message names it).

    Examples
    --------
    >>> import flexase
    >>> gust = flexase.Gust(u_g_m_s=0.2, t_g_s=1.0)
    >>> gust.kind, gust.shape, gust.gust_start_s
    ('darpa', 'cosine', 0.0)
    """

    u_g_m_s: float = 0.0
    t_g_s: float = 1.0
    gust_start_s: float = 0.0
    shape: str = "cosine"
    kind: str = "darpa"
    gradient_length_m: float | None = None
    sigma_m_s: float | None = None
    scale_length_m: float | None = None
    seed: int | None = None
    fade_in_s: float | None = None

    def __post_init__(self):
        for name in ("u_g_m_s", "t_g_s", "gust_start_s"):
            object.__setattr__(self, name, _number(getattr(self, name), _GF[name]))
        if self.shape is None:
            raise InputError("shape = None: no gust is the value None, not a Gust")
        gust_shape_code(self.shape)
        if self.kind not in GUST_KINDS:
            raise InputError(f"kind = {self.kind!r} out of range: one of {GUST_KINDS}")
        if (self.kind == "one_minus_cosine") != (self.gradient_length_m is not None):
            raise InputError("gradient_length_m: given for a one_minus_cosine gust only "
                             f"(kind = {self.kind!r}, gradient_length_m = {self.gradient_length_m!r})")
        if self.gradient_length_m is not None:
            object.__setattr__(self, "gradient_length_m", _number(self.gradient_length_m, _GRADIENT_LENGTH))
        turbulence = ("sigma_m_s", "scale_length_m", "seed", "fade_in_s")
        if self.kind != "von_karman":
            given = [n for n in turbulence if getattr(self, n) is not None]
            if given:
                raise InputError(f"{given[0]}: given for a von_karman gust only (kind = {self.kind!r})")
            return
        if self.u_g_m_s != 0.0:
            raise InputError(f"u_g_m_s = {self.u_g_m_s:g}: a von_karman gust has no DARPA strength (give 0)")
        if self.sigma_m_s is None or self.scale_length_m is None or self.seed is None:
            raise InputError("sigma_m_s, scale_length_m and seed: required for a von_karman gust")
        sigma = _number(self.sigma_m_s, _GF["sigma_m_s"])
        if sigma <= 0.0:
            raise InputError(f"sigma_m_s = {sigma:g} out of range: must be > 0 for a von_karman gust")
        object.__setattr__(self, "sigma_m_s", sigma)
        object.__setattr__(self, "scale_length_m", _number(self.scale_length_m, _GF["scale_length_m"]))
        object.__setattr__(self, "seed", _integer(self.seed, _GF["seed"]))
        object.__setattr__(self, "fade_in_s", _number(0.0 if self.fade_in_s is None else self.fade_in_s,
                                                      _GF["fade_in_s"]))

    @classmethod
    def one_minus_cosine(cls, u_g_m_s: float, gradient_length_m: float, airspeed_m_s: float, *,
                         gust_start_s: float = 0.0, shape: str = "cosine") -> "Gust":
        """A discrete 1-cos gust of gradient length H [m] met at airspeed V [m/s]: the
        DARPA profile of duration ``t_g_s = 2 H / V``.

        Raises
        ------
        flexase.errors.InputError
            H or V not > 0, or another field out of range.
        """
        h = _number(gradient_length_m, _GRADIENT_LENGTH)
        v = _number(airspeed_m_s, _AIRSPEED)
        return cls(u_g_m_s=u_g_m_s, t_g_s=2.0 * h / v, gust_start_s=gust_start_s, shape=shape,
                   kind="one_minus_cosine", gradient_length_m=h)

    @classmethod
    def von_karman(cls, sigma_m_s: float, scale_length_m: float, seed: int, duration_s: float, *,
                   fade_in_s: float = 0.0, gust_start_s: float = 0.0, shape: str = "uniform") -> "Gust":
        """Von Karman vertical turbulence (:mod:`flexase.aero.turbulence`): r.m.s. sigma [m/s]
        > 0, scale length L [m] > 0, white-noise ``seed`` >= 0, a record of ``duration_s`` [s]
        from ``gust_start_s`` (zero after it), faded in over ``fade_in_s`` [s].

        Raises
        ------
        flexase.errors.InputError
            A field out of range (named).
        """
        return cls(u_g_m_s=0.0, t_g_s=duration_s, gust_start_s=gust_start_s, shape=shape, kind="von_karman",
                   sigma_m_s=sigma_m_s, scale_length_m=scale_length_m, seed=seed, fade_in_s=fade_in_s)

    @staticmethod
    def none() -> None:
        """No gust (no gust shape: the plant takes no gust input): ``None``."""
        return None

    @property
    def shape_code(self) -> int:
        """The FMU ``gust_shape`` code of :attr:`shape`."""
        return GUST_SHAPE_CODES[self.shape]

    def fmu_parameters(self) -> dict:
        """The plant FMU's gust parameters (:data:`GUST_FIELDS`, then :data:`TURBULENCE_FIELDS`):
        ``gust_shape`` code, ``u_g_m_s``, ``t_g_s``, ``gust_start_s``, ``sigma_m_s`` (0: no
        turbulence), ``scale_length_m``, ``seed``, ``fade_in_s``."""
        turbulence = self.kind == "von_karman"
        return {"gust_shape": self.shape_code, "u_g_m_s": self.u_g_m_s, "t_g_s": self.t_g_s,
                "gust_start_s": self.gust_start_s, "sigma_m_s": self.sigma_m_s if turbulence else 0.0,
                "scale_length_m": self.scale_length_m if turbulence else DEFAULT_SCALE_LENGTH_M,
                "seed": self.seed if turbulence else 0, "fade_in_s": self.fade_in_s if turbulence else 0.0}

    @staticmethod
    def fmu_parameters_of(gust: "Gust | None") -> dict:
        """:meth:`fmu_parameters` of ``gust``, ``None`` included (``gust_shape`` 0)."""
        if gust is None:
            return {"gust_shape": NO_GUST_CODE, "u_g_m_s": 0.0, "t_g_s": 1.0, "gust_start_s": 0.0, "sigma_m_s": 0.0,
                    "scale_length_m": DEFAULT_SCALE_LENGTH_M, "seed": 0, "fade_in_s": 0.0}
        return gust.fmu_parameters()


# ----------------------------------------------------------------------------- plant
START_AT_TRIM = Field("start_at_trim", "", "Boolean",
                      "start from the trim (free-flying models) instead of the undeformed state; the "
                      "inputs stay as set: feed them the calculated parameters trim.<input>")
"""The FMU's ``start_at_trim`` parameter (an argument of ``initialize``, not a plant parameter)."""

PLANT_FIELDS = (
    Field("airspeed_m_s", "m/s", "Real", "flight speed (clamped wing: freestream speed), > 0", minimum=0.0),
    Field("air_density_kg_m3", "kg/m3", "Real", "air density, >= 0", minimum=0.0),
    Field("payload_kg", "kg", "Real", "payload mass, 0..max of the model file", minimum=0.0),
    Field("n_modes", "", "Integer",
          "modes in the basis, rigid-body modes included (free: 6 rigid + symmetric elastic)", minimum=1),
    *GUST_FIELDS,
    Field("max_step_s", "s", "Real", "largest internal integration step, > 0", minimum=0.0, exclusive=True),
    Field("modal_bound", "", "Real", "divergence bound on |q1|, |q2|, |qa|, > 0", minimum=0.0,
          exclusive=True, fmu=False),
    *TURBULENCE_FIELDS,
)
"""Every plant parameter, the gust's as its FMU parameters (:data:`GUST_FIELDS`)."""
_PF = {f.name: f for f in PLANT_FIELDS}

FMU_PARAMETERS = (*PLANT_FIELDS[:4], START_AT_TRIM, *(f for f in PLANT_FIELDS[4:] if f.fmu))
"""The ``FlexibleAircraft`` FMU's fixed parameters, in the order of their value references
(the actuator-limit parameters, which depend on the model, follow the outputs)."""


@dataclass(frozen=True)
class PlantParameters:
    """The parameters of :class:`flexase.runtime.plant.AircraftPlant` (:data:`PLANT_FIELDS`).

    Attributes
    ----------
    airspeed_m_s : float
        Flight speed [m/s], >= 0 (> 0 for a model with aerodynamics, checked by the plant).
    air_density_kg_m3 : float
        [kg/m^3], >= 0.
    payload_kg : float
        Payload mass [kg], >= 0 (at most the model's maximum, checked by the plant).
    n_modes : int
        Total modes, rigid-body modes included, >= 1 (the model's range: the plant).
    gust : Gust or None
        The gust (None: no gust shape, no gust input).
    max_step_s : float
        Largest internal integration step [s], > 0.
    modal_bound : float
        ``|q1|``, ``|q2|``, ``|qa|`` beyond this mark the run as diverged, > 0.

    Raises
    ------
    flexase.errors.PlantError
        A field of the wrong type or out of range (the message names it).

    Examples
    --------
    >>> import flexase
    >>> p = flexase.PlantParameters(airspeed_m_s=12.2, air_density_kg_m3=0.0889, payload_kg=227.0, n_modes=30)
    >>> p.gust_shape, p.fmu_values()["n_modes"]
    ('cosine', 30)
    """

    airspeed_m_s: float
    air_density_kg_m3: float
    payload_kg: float
    n_modes: int
    gust: Gust | None = Gust()
    max_step_s: float = DEFAULT_MAX_STEP_S
    modal_bound: float = MODAL_BOUND

    def __post_init__(self):
        for name in ("airspeed_m_s", "air_density_kg_m3", "payload_kg", "max_step_s", "modal_bound"):
            object.__setattr__(self, name, _number(getattr(self, name), _PF[name], PlantError))
        object.__setattr__(self, "n_modes", _integer(self.n_modes, _PF["n_modes"], PlantError))
        if self.gust is not None and not isinstance(self.gust, Gust):
            raise PlantError(f"gust = {self.gust!r}: expected a flexase.params.Gust or None")

    @property
    def gust_shape(self) -> str | None:
        """The gust's spatial shape (None without gust)."""
        return None if self.gust is None else self.gust.shape

    def fmu_values(self) -> dict:
        """The plant FMU's parameter values of these parameters (:data:`FMU_PARAMETERS`
        without ``start_at_trim``), by name."""
        values = {"airspeed_m_s": self.airspeed_m_s, "air_density_kg_m3": self.air_density_kg_m3,
                  "payload_kg": self.payload_kg, "n_modes": self.n_modes, **Gust.fmu_parameters_of(self.gust),
                  "max_step_s": self.max_step_s}
        return {f.name: values[f.name] for f in FMU_PARAMETERS if f.name in values}
