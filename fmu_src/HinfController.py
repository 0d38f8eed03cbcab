"""HinfController -- pythonfmu co-simulation slave for a linear state-space controller.

The controller is read from ``controller.npz`` (layout: ``flexase.fmi.controller_file``)
and works on deviations from an operating point while exchanging absolute signals::

    dz/dt = A z + B (y - y0)            y : plant measurements  (FMU inputs)
    u     = u0 + C z + D (y - y0)       u : plant commands      (FMU outputs)

Each ``doStep(t, h)`` advances ``z`` by the exact zero-order-hold discretisation for the
communication step ``h`` (input held at the value set before the step)::

    expm([[A, B], [0, 0]] h) = [[Ad, Bd], [0, I]],   z+ = Ad z + Bd (y - y0)

computed at the first step of each ``h`` and cached per ``h``.

Where the controller file is found
----------------------------------
1. ``<resources>/controller.npz``: at run time ``resources`` is the FMU's unpacked
   ``resources`` folder.  At build time pythonfmu 0.7 instantiates the class once to write
   modelDescription.xml, with ``resources`` = its staging folder that already holds the
   project files passed to the builder -- so building with the controller file passed as
   a project file named ``controller.npz`` needs nothing else (``flexase.fmi.build`` does
   this).
2. Otherwise the file named by the environment variable ``FLEXASE_CONTROLLER_NPZ`` (only
   a fallback, for builders that do not stage project files or for instantiating the
   class directly in Python; a bundled file always wins).

Variables (value references in this order)
------------------------------------------
* inputs     ``<input_names>``   Real, continuous, start = y0 (absolute measurements);
* outputs    ``<output_names>``  Real, continuous; ``initial="exact"`` (start = u0) for an
  output without feed-through (zero row of D), ``initial="calculated"`` otherwise;
* parameters ``y0.<input>``, ``u0.<output>``  Real, fixed: the operating point, to be set
  (if at all) before ``fmi2ExitInitializationMode``; a host that starts the plant away
  from the design point sets ``y0.*`` to the plant's initial outputs;
* parameter  ``enabled``         Boolean, tunable: ``false`` holds ``u = u0`` and freezes z;
* calculated parameter ``nz``    Integer: number of controller states.

Errors
------
pythonfmu 0.7 turns a Python exception into ``fmi2Fatal`` (and releases the instance),
``do_step`` returning ``False`` into ``fmi2Discard``; every other call returns ``fmi2OK``
whatever the slave does, so ``fmi2Error`` cannot be produced from Python.  So this slave
never raises after instantiation: a non-finite input or parameter is logged with status
``fmi2Error`` naming the variable, and the next ``doStep`` logs again and returns
``False`` (host sees ``fmi2Discard``), leaving the state untouched.  An operating-point
parameter ``y0.*``/``u0.*`` set after initialisation is ignored (logged).  Calls in the
wrong FMI state, a bad step size or communication point and invalid FMU states are
rejected by :class:`pyfmu_checks.CheckedSlave` (logged, no effect).

This module imports numpy, pythonfmu and its two bundled helpers (``pyfmu_host``,
``pyfmu_checks``, standard library only) -- never flexase or scipy: all pythonfmu
FMUs of a process share ``sys.modules``.
"""

from __future__ import annotations

try:  # first: makes libpython's symbols global before any extension module loads
    import pyfmu_host
except ModuleNotFoundError:  # imported from its file, not from an FMU: the helper is beside it
    import os
    import sys

    sys.path.append(os.path.dirname(os.path.abspath(__file__)))
    import pyfmu_host

import math  # noqa: E402
import os  # noqa: E402
import weakref  # noqa: E402
from pathlib import Path  # noqa: E402

pyfmu_host.require(Path(__file__).resolve().parent, ("numpy",), "HinfController FMU")

import numpy as np  # noqa: E402
from pyfmu_checks import CheckedSlave, all_finite, unit_definitions  # noqa: E402
from pythonfmu import Fmi2Causality, Fmi2Variability  # noqa: E402
from pythonfmu.default_experiment import DefaultExperiment  # noqa: E402
from pythonfmu.enums import Fmi2Initial, Fmi2Status  # noqa: E402
from pythonfmu.variables import Boolean, Integer, Real  # noqa: E402

CONTROLLER_FILE_NAME = "controller.npz"
CONTROLLER_FILE_ENV = "FLEXASE_CONTROLLER_NPZ"
_RESERVED_NAMES = ("enabled", "nz")
_RESERVED_PREFIXES = ("y0.", "u0.")
_MAX_CACHED_STEPS = 32
DEFAULT_EXPERIMENT_S = (0.0, 10.0, 0.01)
"""(start, stop, communication step) [s] of the DefaultExperiment: the plant FMU's."""


# --------------------------------------------------------------------------------------
# numpy-only matrix exponential and zero-order-hold discretisation
# --------------------------------------------------------------------------------------
# Pade(6, 6) coefficients c_k = (2q-k)! q! / ((2q)! k! (q-k)!), q = 6.
_PADE6 = (1.0, 1.0 / 2, 5.0 / 44, 1.0 / 66, 1.0 / 792, 1.0 / 15840, 1.0 / 665280)


def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a (6, 6) Pade approximant.

    The matrix is scaled by ``2**-s`` so that its infinity norm is at most 1/2, where the
    Pade(6, 6) truncation error is below 4e-16 (Golub & Van Loan, Alg. 11.3.1), and the
    result is squared ``s`` times.

    Parameters
    ----------
    M : numpy.ndarray, shape (n, n)
        Real square matrix (n may be 0).

    Returns
    -------
    numpy.ndarray, shape (n, n)
        ``exp(M)``.
    """
    M = np.asarray(M, dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(f"expm needs a square matrix, got shape {M.shape}")
    n = M.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    norm = float(np.max(np.sum(np.abs(M), axis=1)))
    if not np.isfinite(norm):
        raise ValueError("expm: matrix has non-finite entries")
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = M / (2.0 ** s)
    eye = np.eye(n)
    Xk = eye
    N = _PADE6[0] * eye
    Dn = _PADE6[0] * eye
    for k in range(1, len(_PADE6)):
        Xk = Xk @ X
        term = _PADE6[k] * Xk
        N = N + term
        Dn = Dn + term if k % 2 == 0 else Dn - term
    E = np.linalg.solve(Dn, N)
    for _ in range(s):
        E = E @ E
    return E


def zoh_discretise(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``dz/dt = A z + B w`` over a step ``h``.

    Parameters
    ----------
    A : numpy.ndarray, shape (nz, nz)
        State matrix [1/s].
    B : numpy.ndarray, shape (nz, nw)
        Input matrix.
    h : float
        Step [s], > 0.

    Returns
    -------
    Ad : numpy.ndarray, shape (nz, nz)
        ``exp(A h)``.
    Bd : numpy.ndarray, shape (nz, nw)
        ``int_0^h exp(A s) ds B``.
    """
    nz, nw = B.shape
    aug = np.zeros((nz + nw, nz + nw))
    aug[:nz, :nz] = A * h
    aug[:nz, nz:] = B * h
    E = expm(aug)
    return E[:nz, :nz].copy(), E[:nz, nz:].copy()


# --------------------------------------------------------------------------------------
# controller file
# --------------------------------------------------------------------------------------
def locate_controller_file(resources: str | None) -> Path:
    """Return the controller file to use (see module docstring for the search order).

    Parameters
    ----------
    resources : str or None
        The slave's resources folder.

    Raises
    ------
    FileNotFoundError
        Listing the places searched.
    """
    searched = []
    if resources:
        bundled = Path(resources) / CONTROLLER_FILE_NAME
        if bundled.is_file():
            return bundled
        searched.append(str(bundled))
    env = os.environ.get(CONTROLLER_FILE_ENV)
    if env:
        if Path(env).is_file():
            return Path(env)
        searched.append(f"{env} (from ${CONTROLLER_FILE_ENV})")
    else:
        searched.append(f"${CONTROLLER_FILE_ENV} (not set)")
    raise FileNotFoundError(
        f"HinfController: no controller file; searched {', '.join(searched)}. Build the FMU "
        f"with the controller file bundled as '{CONTROLLER_FILE_NAME}' "
        f"(flexase.fmi.build.build_controller_fmu) or set ${CONTROLLER_FILE_ENV}."
    )


def read_controller_file(path: Path) -> dict:
    """Read ``controller.npz`` with numpy only and check the shapes.

    Returns
    -------
    dict
        ``A, B, C, D, u0, y0`` as float arrays, ``input_names, input_units,
        output_names, output_units`` as lists of str and ``description`` as str.
    """
    with np.load(path, allow_pickle=False) as npz:
        need = ("A", "B", "C", "D", "u0", "y0",
                "input_names", "input_units", "output_names", "output_units")
        missing = [k for k in need if k not in npz.files]
        if missing:
            raise ValueError(f"{path}: missing keys {missing}")
        out = {k: np.array(npz[k], dtype=float) for k in need[:6]}
        for k in need[6:]:
            out[k] = [str(s) for s in np.atleast_1d(npz[k]).tolist()]
        out["description"] = str(npz["description"]) if "description" in npz.files else ""
    A, D = out["A"], out["D"]
    if D.ndim != 2:
        raise ValueError(f"{path}: D must be 2-D, got shape {D.shape}")
    nu, ny = D.shape
    nz = A.shape[0] if A.ndim == 2 else -1
    expected = {"A": (nz, nz), "B": (nz, ny), "C": (nu, nz), "D": (nu, ny),
                "u0": (nu,), "y0": (ny,)}
    for key, shape in expected.items():
        if out[key].size == 0 and 0 in shape:
            out[key] = out[key].reshape(shape)
        if out[key].shape != shape or nz < 0:
            raise ValueError(f"{path}: {key} has shape {out[key].shape}, expected {shape}")
        if not np.all(np.isfinite(out[key])):
            raise ValueError(f"{path}: {key} has non-finite entries")
    for key, n in (("input_names", ny), ("input_units", ny),
                   ("output_names", nu), ("output_units", nu)):
        if len(out[key]) != n:
            raise ValueError(f"{path}: {key} has {len(out[key])} entries, expected {n}")
    names = out["input_names"] + out["output_names"]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: input/output names are not unique: {names}")
    for name in names:
        if name in _RESERVED_NAMES or name.startswith(_RESERVED_PREFIXES):
            raise ValueError(
                f"{path}: signal name {name!r} clashes with the FMU's own variables "
                f"{_RESERVED_NAMES} / {_RESERVED_PREFIXES}*"
            )
    return out


# --------------------------------------------------------------------------------------
# the slave
# --------------------------------------------------------------------------------------
class HinfController(CheckedSlave):
    """Linear state-space controller from a bundled ``controller.npz`` (see module doc)."""

    author = "flexase"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        me = weakref.proxy(self)  # the variables' getters and setters: no cycle (CheckedSlave)
        if pyfmu_host.register_clean_exit(self.resources, type(self).__name__):
            pyfmu_host.leave_host_path(self.resources)  # not at build time: pythonfmu's own entry
        self.log(f"HinfController: {pyfmu_host.versions_line(('numpy',))}; compute path: numpy "
                 "(a linear state-space update)", Fmi2Status.ok)
        data = read_controller_file(locate_controller_file(self.resources))
        self.description = data["description"] or (
            "Linear continuous-time state-space controller, exact ZOH per communication step")
        start, stop, step = DEFAULT_EXPERIMENT_S
        self.default_experiment = DefaultExperiment(start_time=start, stop_time=stop, step_size=step)
        self._A, self._B, self._C, self._D = data["A"], data["B"], data["C"], data["D"]
        self._input_names = data["input_names"]
        self._output_names = data["output_names"]
        self._units = dict(zip(self._input_names, data["input_units"]))
        self._units.update(zip(self._output_names, data["output_units"]))
        self._units.update({f"y0.{n}": u for n, u in zip(self._input_names, data["input_units"])})
        self._units.update({f"u0.{n}": u for n, u in zip(self._output_names, data["output_units"])})
        nu, ny = self._D.shape
        self.nz = int(self._A.shape[0])
        self.enabled = True
        self._y0 = data["y0"].copy()
        self._u0 = data["u0"].copy()
        self._y = data["y0"].copy()          # absolute inputs, held over a step
        self._z = np.zeros(self.nz)          # controller state (deviation form)
        self._u_cache: np.ndarray | None = None
        self._zoh_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._feedthrough = [bool(np.any(self._D[i] != 0.0)) for i in range(nu)]
        self._direct = any(self._feedthrough)  # u depends on y at once (D != 0)
        self._fixed_finite: bool | None = None  # y0 and u0 all finite (None: not known since set)

        for i, name in enumerate(self._input_names):
            self.register_variable(Real(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=f"measurement (absolute) [{data['input_units'][i]}]",
                getter=lambda i=i: me._y[i],
                setter=lambda v, i=i: me._set_vector(me._y, i, v, me._input_names[i]),
            ))
        for i, name in enumerate(self._output_names):
            self.register_variable(Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.calculated if self._feedthrough[i] else Fmi2Initial.exact,
                description=f"command (absolute) [{data['output_units'][i]}]",
                getter=lambda i=i: me._outputs()[i],
            ))
        for i, name in enumerate(self._input_names):
            self.register_variable(Real(
                f"y0.{name}", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact,
                description=f"operating-point value of input {name}",
                getter=lambda i=i: me._y0[i],
                setter=lambda v, i=i: me._set_fixed(me._y0, i, v, f"y0.{me._input_names[i]}"),
            ))
        for i, name in enumerate(self._output_names):
            self.register_variable(Real(
                f"u0.{name}", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact,
                description=f"operating-point value of output {name}",
                getter=lambda i=i: me._u0[i],
                setter=lambda v, i=i: me._set_fixed(me._u0, i, v, f"u0.{me._output_names[i]}"),
            ))
        self.register_variable(Boolean(
            "enabled", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
            initial=Fmi2Initial.exact,
            description="false: hold u = u0 and freeze the controller state",
            setter=lambda v: me._set_enabled(v),
        ))
        self.register_variable(Integer(
            "nz", causality=Fmi2Causality.calculatedParameter, variability=Fmi2Variability.fixed,
            initial=Fmi2Initial.calculated, description="number of controller states",
        ))
        # value reference -> index of a measurement or a command (the tables of CheckedSlave.planned)
        vr = {v.name: v.value_reference for v in self.vars.values()}
        self._input_index = {vr[n]: i for i, n in enumerate(self._input_names)}
        self._output_index = {vr[n]: i for i, n in enumerate(self._output_names)}

    # ---- signal handling ------------------------------------------------------------
    def _set_vector(self, vector: np.ndarray, i: int, value, name: str) -> None:
        value = float(value)
        vector[i] = value
        self._u_cache = None
        if not math.isfinite(value):
            self.log(f"variable '{name}' was set to {value!r}: non-finite values are rejected; "
                     f"the next doStep fails", Fmi2Status.error)

    def _set_fixed(self, vector: np.ndarray, i: int, value, name: str) -> None:
        if self.initialised:
            self.error(f"parameter '{name}' is fixed: the value {value!r} set after initialisation "
                       f"is ignored (it stays {float(vector[i])!r})")
            return
        self._fixed_finite = None
        self._set_vector(vector, i, value, name)

    def set_real(self, vrs, values):
        """fmi2SetReal; finite measurements at once (before each doStep), any other write
        checked one by one (CheckedSlave, which logs what it rejects)."""
        plan = self.planned(self._write_plans, vrs, self._input_index)
        if plan is not None and len(values) == len(plan) and all_finite(values):
            self._y[plan] = values
            self._u_cache = None
            return
        super().set_real(vrs, values)

    def get_real(self, vrs):
        """fmi2GetReal; commands at once (after each doStep), any other read checked."""
        plan = self.planned(self._read_plans, vrs, self._output_index)
        if plan is None:
            return super().get_real(vrs)
        u = self._outputs().tolist()
        return [u[i] for i in plan]

    def _set_enabled(self, value) -> None:
        self.enabled = bool(value)
        self._u_cache = None

    def _outputs(self) -> np.ndarray:
        if self._u_cache is None:
            if self.enabled:
                self._u_cache = self._u0 + self._C @ self._z
                if self._direct:
                    self._u_cache += self._D @ (self._y - self._y0)
            else:
                self._u_cache = self._u0.copy()
        return self._u_cache

    def _non_finite(self) -> list[str]:
        if self._fixed_finite is None:
            self._fixed_finite = bool(np.isfinite(self._y0.sum() + self._u0.sum()))
        if self._fixed_finite and math.isfinite(self._y.sum()):  # the check of every step
            return []
        bad = [f"{n}={float(v)!r}" for n, v in zip(self._input_names, self._y) if not np.isfinite(v)]
        bad += [f"y0.{n}={float(v)!r}" for n, v in zip(self._input_names, self._y0) if not np.isfinite(v)]
        bad += [f"u0.{n}={float(v)!r}" for n, v in zip(self._output_names, self._u0) if not np.isfinite(v)]
        return bad

    def _zoh(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        if h not in self._zoh_cache:
            if len(self._zoh_cache) >= _MAX_CACHED_STEPS:
                self._zoh_cache.clear()
            self._zoh_cache[h] = zoh_discretise(self._A, self._B, h)
        return self._zoh_cache[h]

    # ---- FMI ------------------------------------------------------------------------
    def step(self, current_time: float, step_size: float) -> bool:
        bad = self._non_finite()
        if bad:
            self.error(f"doStep at t = {current_time:g} s rejected: non-finite variable(s) "
                       f"{', '.join(bad)}; controller state kept")
            return False
        if not self.enabled or self.nz == 0:
            return True
        try:
            Ad, Bd = self._zoh(step_size)
            with np.errstate(over="ignore", invalid="ignore"):
                z_new = Ad @ self._z + Bd @ (self._y - self._y0)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            self.error(f"doStep at t = {current_time:g} s, h = {step_size:g} s rejected: no "
                       f"zero-order-hold discretisation for this step ({exc}); state kept")
            return False
        if not np.isfinite(z_new).all():
            self.error(f"doStep at t = {current_time:g} s: controller state became non-finite; "
                       "state kept")
            return False
        self._z = z_new
        self._u_cache = None
        return True

    def _get_fmu_state(self) -> dict:
        return {"z": self._z.tolist(), "y": self._y.tolist(), "y0": self._y0.tolist(),
                "u0": self._u0.tolist(), "enabled": bool(self.enabled),
                "sequence": self.sequence_state()}

    def invalid_state(self, state) -> str | None:
        problem = super().invalid_state(state)
        if problem is not None:
            return problem
        sizes = {"z": self.nz, "y": len(self._input_names), "y0": len(self._input_names),
                 "u0": len(self._output_names)}
        for key, n in sizes.items():
            value = state.get(key)
            if not (isinstance(value, list) and len(value) == n
                    and all(isinstance(v, (int, float)) for v in value)):
                return f"not an FMU state of this controller ('{key}' is not {n} numbers)"
        if not isinstance(state.get("enabled"), bool):
            return "not an FMU state of this controller (no 'enabled' flag)"
        return None

    def _set_fmu_state(self, state: dict) -> None:
        problem = self.invalid_state(state)
        if problem is not None:
            return self.refuse_state(problem)
        self._z = np.array(state["z"], dtype=float).reshape(self.nz)
        self._y = np.array(state["y"], dtype=float)
        self._y0 = np.array(state["y0"], dtype=float)
        self._u0 = np.array(state["u0"], dtype=float)
        self.enabled = state["enabled"]
        self._u_cache = None
        self._fixed_finite = None
        self.restore_sequence_state(state["sequence"])

    # ---- modelDescription.xml -------------------------------------------------------
    def to_xml(self, model_options=dict()):
        """pythonfmu's XML plus units, output dependencies, InitialUnknowns, state flags."""
        from xml.etree.ElementTree import SubElement

        root = super().to_xml(model_options)
        cosim = root.find("CoSimulation")
        cosim.set("canGetAndSetFMUstate", "true")
        cosim.set("canSerializeFMUstate", "true")

        units = [u for u in self._units.values() if u]
        if units:
            root.insert(list(root).index(cosim) + 1, unit_definitions(units))

        index = {}  # name -> 1-based index in ModelVariables
        for k, sv in enumerate(root.find("ModelVariables").findall("ScalarVariable"), start=1):
            name = sv.get("name")
            index[name] = k
            real = sv.find("Real")
            if real is not None and self._units.get(name):
                real.set("unit", self._units[name])
            if real is not None and real.get("start") is not None:  # exact (pythonfmu: 16 digits)
                real.set("start", repr(float(self.vars[int(sv.get("valueReference"))].getter())))

        structure = root.find("ModelStructure")
        input_idx = [index[n] for n in self._input_names]
        for unknown in structure.find("Outputs").findall("Unknown"):
            i = [index[n] for n in self._output_names].index(int(unknown.get("index")))
            deps = [str(input_idx[j]) for j in range(len(input_idx)) if self._D[i, j] != 0.0]
            unknown.set("dependencies", " ".join(deps))
        initial = SubElement(structure, "InitialUnknowns")
        for i, name in enumerate(self._output_names):
            if self._feedthrough[i]:
                SubElement(initial, "Unknown", {"index": str(index[name])})
        SubElement(initial, "Unknown", {"index": str(index["nz"])})
        return root
