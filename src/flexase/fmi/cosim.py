"""Closed-loop co-simulation of a plant FMU and a controller FMU with fmpy.

:func:`cosimulate` runs two FMI 2.0 co-simulation FMUs with fmpy's low-level API
(``read_model_description``, ``extract``, ``FMU2Slave``) at a fixed communication step.

Connections (by name)
---------------------
Every controller input is fed by the plant output of the same name, every controller
output feeds the plant input of the same name (:func:`flexase.fmi.connect.connect_by_name`; a missing partner
is an error listing the unmatched names).  Other plant inputs are *exogenous*: they keep
their start values or are driven by ``gust`` / ``input_csv``.  A plant Boolean output
``diverged`` (optional) stops the run when it turns true.

Initialisation handshake
------------------------
1. Both FMUs are instantiated and ``fmi2SetupExperiment(0, t_end)`` is called.
2. Plant, before ``fmi2EnterInitializationMode``: the Boolean parameter ``start_at_trim``
   (if the plant has one) is set to ``start_at_trim``; constant ``gust`` entries are set;
   the controller-driven inputs get the controller's operating-point commands ``u0``
   (start values of its ``u0.<name>`` parameters); exogenous inputs get their t = 0 values.
   Then the plant enters initialisation.  With ``start_at_trim``, every plant input that
   has a calculated parameter ``trim.<input>`` (the trim of the plant's parameters, e.g.
   at another payload) and is neither driven by ``gust``/``input_csv`` nor set as a
   constant gets that value -- the controller-driven ones included, until the
   controller's ``u(0)`` replaces them -- so the plant starts trimmed.  The plant exits
   initialisation, and its outputs ``y(0)`` are read.
3. Controller, in initialisation mode: if ``start_at_trim`` the operating-point
   parameters ``y0.<name>`` are set to the plant's initial outputs ``y(0)`` (so the run
   starts with zero deviation even if the plant's trim differs slightly from the design
   point -- the difference is reported in ``CosimResult.messages``); otherwise the
   controller keeps the ``y0`` of its controller file and sees ``y(0) - y0``.  With
   ``align_commands`` (and ``start_at_trim``) its command operating point ``u0.<name>`` is
   set to the plant's trim ``trim.<name>`` (a plant without these parameters: its inputs
   after initialisation), so a controller designed at another payload or airspeed holds
   this trim without an initial step.  Its inputs
   are set to ``y(0)``, it exits initialisation, and its outputs ``u(0)`` are set as plant
   inputs.

Stepping (Gauss-Seidel, plant first)
------------------------------------
For ``t_k = k h``: set exogenous plant inputs ``w(t_k)``; plant ``doStep(t_k, h)``; read
plant outputs ``y_{k+1}``; set them as controller inputs; controller ``doStep(t_k, h)``;
read controller outputs ``u_{k+1}`` and set them as plant inputs.  Both FMUs hold their
inputs over the step (zero-order hold), so the scheme is first-order accurate in ``h``.

A ``doStep`` that returns discard/error/fatal, a failing get/set call, or ``diverged =
true`` ends the run with status ``"diverged at t = ... s: <reason>"``; all rows computed
so far are kept (and written, when ``out_dir`` is given); the time in the status is that
of the last row (a failed plant step leaves no row, a failed controller step leaves a row
with plant outputs and ``nan`` commands).  A failing initialisation gives the status
``"failed at initialisation: <reason>"`` and no rows.  Instances are always
terminated and freed (an instance that returned fmi2Fatal is only abandoned, as the FMI
standard requires).

Limits, streaming and interruption
----------------------------------
The run is refused before any FMU is loaded when it has more steps than
:data:`flexase.limits.STEPS`, and before instantiation when its rows would need more memory
than :data:`flexase.limits.MEMORY`.  With ``out_dir`` every row is appended to ``cosim.csv``
as it is computed (:class:`flexase.io.rows.RowWriter`).  A first Ctrl-C (SIGINT) stops the
run after the current step with the status ``"interrupted at t = ... s"``, every row kept
and the status file and plots written (:mod:`flexase.io.interrupt`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from flexase import limits
from flexase.errors import InputError
from flexase.fmi.connect import Link, connect_by_name, variable_unit
from flexase.fmi.instance import Instance, StepFailed
from flexase.io import interrupt
from flexase.io.outputs import output_folder
from flexase.io.rows import RowWriter
from flexase.model import values as val
from flexase.params import Gust

__all__ = [
    "CosimResult",
    "Link",
    "connect_by_name",
    "cosimulate",
    "read_csv",
    "write_csv",
]

# --------------------------------------------------------------------------------------
# result
# --------------------------------------------------------------------------------------
@dataclass
class CosimResult:
    """Time histories of a co-simulation.

    Attributes
    ----------
    data : numpy.ndarray, shape (n_rows,)
        Structured array: field ``time`` [s] and one float64 field per signal (plant
        outputs, controller outputs, time-varying exogenous plant inputs and, if the plant
        has it, ``diverged`` as 0/1).  Row k holds the values at ``t_k = k step``.
    units : dict of str to str
        Unit of every field ('' when undeclared).
    origin : dict of str to str
        ``"plant output"``, ``"controller output"``, ``"exogenous input"`` or ``"flag"``
        (``time`` has ``"time"``).
    status : str
        ``"completed"``, ``"diverged at t = ... s: <reason>"``, ``"cancelled at t = ... s"``,
        ``"interrupted at t = ... s"`` or ``"failed at initialisation: <reason>"``.
    step, t_end : float
        Communication step and requested end time [s].
    operating_point : dict of str to float
        Controller ``y0.*`` / ``u0.*`` parameters as used in the run.
    parameters : dict of str to float
        Plant parameters and constant inputs set before initialisation.
    messages : list of str
        Log messages of both FMUs (``"[instance] STATUS: text"``) and of the handshake.
    """

    data: np.ndarray
    units: dict[str, str]
    origin: dict[str, str]
    status: str
    step: float
    t_end: float
    operating_point: dict[str, float] = field(default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)

    @property
    def time(self) -> np.ndarray:
        """Communication points [s], shape (n_rows,)."""
        return self.data["time"]

    @property
    def names(self) -> tuple[str, ...]:
        """Signal names (without ``time``), in column order."""
        return tuple(n for n in self.data.dtype.names if n != "time")

    @property
    def completed(self) -> bool:
        """True if the run reached ``t_end``."""
        return self.status == "completed"

    @property
    def interrupted(self) -> bool:
        """True if Ctrl-C stopped the run (:mod:`flexase.io.interrupt`)."""
        return self.status.startswith("interrupted at t = ")

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.data.dtype.names:
            raise KeyError(f"no signal {name!r}; signals: {list(self.names)}")
        return self.data[name]

    def __len__(self) -> int:
        return len(self.data)


def write_csv(result: CosimResult, path: str | PathLike) -> Path:
    """Write a result as CSV: header ``time [s],<name> [<unit>],...``, one row per point.

    Values are written with 17 significant digits (exact round trip); a missing value
    (e.g. controller outputs of a failed last step) is ``nan``.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = result.data.dtype.names
    header = ",".join(f"{n} [{result.units.get(n, '')}]" for n in names)
    table = np.column_stack([result.data[n].astype(float) for n in names]) if len(result) else \
        np.zeros((0, len(names)))
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.17g")
    return path


def read_csv(path: str | PathLike) -> tuple[list[str], list[str], np.ndarray]:
    """Read a CSV written by :func:`write_csv` (or any CSV with a ``name [unit]`` header).

    Returns
    -------
    names : list of str
    units : list of str
        '' where the header has no ``[unit]``.
    values : numpy.ndarray, shape (n_rows, n_columns)
    """
    path = Path(path)
    try:
        with path.open() as fh:
            header = fh.readline().strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the file ({getattr(exc, 'strerror', None) or exc})") from None
    if not header:
        raise InputError(f"{path}: empty file")
    names, units = [], []
    for col in header.split(","):
        col = col.strip()
        if col.endswith("]") and "[" in col:
            name, unit = col[:-1].split("[", 1)
            names.append(name.strip())
            units.append(unit.strip())
        else:
            names.append(col)
            units.append("")
    try:
        values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise InputError(f"{path}: not a CSV table of numbers below its header ({exc})") from None
    if values.size and values.shape[1] != len(names):
        raise InputError(f"{path}: {values.shape[1]} columns but {len(names)} header names")
    return names, units, values.reshape(-1, len(names))


# --------------------------------------------------------------------------------------
# exogenous inputs
# --------------------------------------------------------------------------------------
def _exogenous(plant: Instance, driven: set[str], gust, input_csv):
    """Split gust / CSV entries into constants (set once) and functions of time."""
    constants: dict[str, float] = {}
    signals: dict[str, Callable[[float], float]] = {}

    def check(name: str, source: str, need_input: bool) -> None:
        v = plant.vars.get(name)
        allowed = ("input",) if need_input else ("input", "parameter")
        if v is None or v.causality not in allowed:
            options = sorted(n for n, x in plant.vars.items() if x.causality in allowed and n not in driven)
            raise InputError(f"{source}: {name!r} is not a plant {' or '.join(allowed)} "
                             f"(available: {options})")
        if name in driven:
            raise InputError(f"{source}: {name!r} is driven by the controller")
        if name in constants or name in signals:
            raise InputError(f"{source}: {name!r} is given twice")

    if isinstance(gust, Gust):
        gust = gust.fmu_parameters()
    for name, value in dict(gust or {}).items():
        if callable(value):
            check(name, "gust", need_input=True)
            if plant.vars[name].type != "Real":
                raise InputError(f"gust: time-varying {name!r} must be a Real input")
            signals[name] = value
        else:
            check(name, "gust", need_input=False)
            constants[name] = value if isinstance(value, bool) else val.argument(value, f"gust[{name!r}]", val.number)
    if input_csv is not None:
        names, _, values = read_csv(input_csv)
        if not names or names[0] != "time":
            raise InputError(f"{input_csv}: the first column must be 'time', got {names[:1]}")
        if len(values) == 0:
            raise InputError(f"{input_csv}: no data rows")
        t = values[:, 0]
        if np.any(np.diff(t) < 0):
            raise InputError(f"{input_csv}: time column must be non-decreasing")
        for j, name in enumerate(names[1:], start=1):
            check(name, str(input_csv), need_input=True)
            col = values[:, j].copy()
            signals[name] = lambda s, col=col: float(np.interp(s, t, col))
    return constants, signals


# --------------------------------------------------------------------------------------
# the run
# --------------------------------------------------------------------------------------
TRIM_PREFIX = "trim."
"""A plant FMU's calculated parameter ``trim.<input>`` is the trim value of ``<input>``."""


def _plant_trim(plant: Instance) -> dict[str, float]:
    """Input name -> the plant's ``trim.<input>`` calculated parameter (read in
    initialisation mode), for the Real inputs that have one with a finite value (a plant
    whose initialisation failed gives NaN: nothing is fed, the failure is reported)."""
    names = [n for n, v in plant.vars.items() if v.causality == "input" and v.type == "Real"
             and (t := plant.vars.get(TRIM_PREFIX + n)) is not None and t.causality == "calculatedParameter"
             and t.type == "Real"]
    values = plant.get_real([TRIM_PREFIX + n for n in names])
    return {n: float(v) for n, v in zip(names, values) if np.isfinite(v)}


def _fmt_t(t: float) -> str:
    return f"{t:.6g}"


def cosimulate(
    plant_fmu: str | PathLike,
    controller_fmu: str | PathLike,
    *,
    step: float,
    t_end: float,
    gust: Gust | Mapping[str, float | Callable[[float], float]] | None = None,
    input_csv: str | PathLike | None = None,
    start_at_trim: bool = True,
    align_commands: bool = False,
    progress: Callable[[float, float], bool | None] | None = None,
    out_dir: str | PathLike | None = None,
) -> CosimResult:
    """Co-simulate plant and controller FMUs in closed loop (see the module docstring).

    Parameters
    ----------
    plant_fmu, controller_fmu : str or path-like
        FMI 2.0 co-simulation FMUs; signals are connected by name.
    step : float
        Communication step h [s], > 0; ``t_end`` must be a multiple of it.
    t_end : float
        End time [s], >= 0 (start time is 0).
    gust : flexase.params.Gust or mapping, optional
        The plant's built-in gust (:class:`flexase.params.Gust`, set as its FMU parameters
        ``gust_shape``, ``u_g_m_s``, ``t_g_s``, ``gust_start_s``), or exogenous plant
        settings by variable name: a number is set once before initialisation (plant
        parameter or input), a callable ``f(t [s]) -> float`` drives a Real plant input at
        every communication point.
    input_csv : str or path-like, optional
        CSV with a first column ``time`` and columns named after plant inputs (headers may
        carry `` [unit]``); interpolated linearly, held constant outside its time range.
    start_at_trim : bool, optional
        Set the plant's ``start_at_trim`` parameter (if any) and align the controller's
        operating point ``y0`` with the plant's initial outputs (handshake).
    align_commands : bool, optional
        With ``start_at_trim``: also set the controller's command operating point ``u0`` to
        the plant's inputs after its initialisation (its trim).
    progress : callable, optional
        ``progress(t, t_end)`` after every step; returning ``False`` cancels the run.
    out_dir : str or path-like, optional
        If given, ``cosim.csv``, ``cosim_status.txt`` and the PNG plots are written there
        (also for a diverged run).

    Returns
    -------
    CosimResult

    Raises
    ------
    flexase.errors.InputError
        An argument of the wrong type, bad step/t_end, names that do not connect, or bad
        ``gust``/``input_csv`` entries.

    Examples
    --------
    Build the two FMUs (a controller designed on 16 modes) and fly them 0.05 s:

    >>> import tempfile, flexase
    >>> from flexase.fmi.build import build_controller_fmu, build_plant_fmu
    >>> folder = tempfile.mkdtemp()
    >>> _ = flexase.design_hinf("models/flying_wing.toml", n_modes=16, checks=False, out=folder)
    >>> plant = build_plant_fmu("models/flying_wing.toml", folder)
    >>> controller = build_controller_fmu(f"{folder}/controller.npz", folder)
    >>> result = flexase.cosimulate(plant, controller, step=0.01, t_end=0.05,
    ...                             gust=flexase.Gust(u_g_m_s=0.2, t_g_s=1.0))
    >>> result.status, len(result.data), float(result.data["time"][-1])
    ('completed', 6, 0.05)
    """
    val.argument(plant_fmu, "plant_fmu", val.file_name)
    val.argument(controller_fmu, "controller_fmu", val.file_name)
    step = val.argument(step, "step", val.number, minimum=0.0, exclusive=True)
    t_end = val.argument(t_end, "t_end", val.number, minimum=0.0)
    n_steps = int(round(t_end / step))
    if abs(n_steps * step - t_end) > 1e-9 * max(1.0, abs(t_end)):
        raise InputError(f"t_end = {t_end} s is not a multiple of step = {step} s")
    if gust is not None and not isinstance(gust, (Gust, Mapping)):
        raise InputError(f"gust = {gust!r}: expected a flexase.params.Gust or a mapping of plant variable names "
                         "to numbers or functions")
    val.argument(input_csv, "input_csv", val.file_name, optional=True)
    val.argument(start_at_trim, "start_at_trim", val.boolean)
    val.argument(align_commands, "align_commands", val.boolean)
    if progress is not None and not callable(progress):
        raise InputError(f"progress = {progress!r}: expected a function progress(t, t_end) or None")
    val.argument(out_dir, "out_dir", val.file_name, optional=True)

    limits.check_run(t_end, step, what="a co-simulation", advice="lengthen --step or shorten --t-end")
    out = None if out_dir is None else output_folder(out_dir, "out_dir")
    messages: list[str] = []
    with interrupt.deferred() as interrupted:
        result = _run(plant_fmu, controller_fmu, step, t_end, n_steps, gust, input_csv, start_at_trim,
                      align_commands, progress, out, messages, interrupted)
    if out is not None:
        (out / "cosim_status.txt").write_text(result.status + "\n" + "\n".join(result.messages) + "\n")
        from flexase.io.plots import plot_cosim_result

        try:
            plot_cosim_result(result, out)
        except (ValueError, OverflowError, RuntimeError) as exc:
            result.messages.append(f"[plots] not drawn: {type(exc).__name__}: {exc}")
            (out / "cosim_status.txt").write_text(result.status + "\n" + "\n".join(result.messages) + "\n")
    return result


def _run(plant_fmu, controller_fmu, step, t_end, n_steps, gust, input_csv, start_at_trim, align_commands,
         progress, out, messages, interrupted) -> CosimResult:
    """The co-simulation of :func:`cosimulate` (checked arguments; ``out``: the output folder or None)."""
    plant = ctrl = rows = None
    try:
        plant = Instance(Path(plant_fmu), "plant", messages)
        ctrl = Instance(Path(controller_fmu), "controller", messages)
        links = connect_by_name(plant.md, ctrl.md)
        ctrl_in = [lk.name for lk in links if lk.source == "plant"]
        ctrl_out = [lk.name for lk in links if lk.source == "controller"]
        constants, signals = _exogenous(plant, set(ctrl_out), gust, input_csv)
        exo = list(signals)
        plant_out = plant.names("output")
        has_flag = "diverged" in plant.vars and plant.vars["diverged"].causality == "output" \
            and plant.vars["diverged"].type == "Boolean"

        columns = ["time"] + plant_out + ctrl_out + exo + (["diverged"] if has_flag else [])
        if len(set(columns)) != len(columns):
            raise InputError(f"duplicate signal names among {columns}")
        limits.check_memory(limits.history_bytes(n_steps + 1, len(columns)),
                            f"a co-simulation of {n_steps + 1:,} rows of {len(columns)} signals",
                            "lengthen --step or shorten --t-end")
        origin = {"time": "time", **{n: "plant output" for n in plant_out},
                  **{n: "controller output" for n in ctrl_out},
                  **{n: "exogenous input" for n in exo}}
        units = {"time": "s", **{n: variable_unit(plant.vars[n]) for n in plant_out + exo},
                 **{n: variable_unit(ctrl.vars[n]) or variable_unit(plant.vars[n]) for n in ctrl_out}}
        if has_flag:
            origin["diverged"], units["diverged"] = "flag", ""
        rows = RowWriter(None if out is None else out / "cosim.csv", [f"{n} [{units.get(n, '')}]" for n in columns])
        status = "completed"
        operating_point: dict[str, float] = {}
        constants_used: dict[str, float] = {}

        def w(t: float) -> np.ndarray:
            return np.array([signals[n](t) for n in exo], dtype=float)

        missing = {"y": np.full(len(plant_out), np.nan), "u": np.full(len(ctrl_out), np.nan),
                   "w": np.full(len(exo), np.nan)}
        flag_part = [float("nan")] * has_flag

        def record(t: float, y=None, u=None, wt=None, flag=None) -> None:  # columns: time, y, u, w, flag
            rows.write(np.concatenate(([t], missing["y"] if y is None else y, missing["u"] if u is None else u,
                                       missing["w"] if wt is None or not exo else wt,
                                       flag_part if flag is None else [float(flag)] * has_flag)))

        # ---- initialisation (handshake, see module docstring) ----------------------
        try:
            plant.instantiate()
            ctrl.instantiate()
            for inst in (plant, ctrl):
                inst.call("fmi2SetupExperiment", inst.fmu.setupExperiment, None, 0.0, float(t_end))
            if "start_at_trim" in plant.vars and plant.vars["start_at_trim"].causality == "parameter":
                plant.set_value("start_at_trim", bool(start_at_trim))
                constants_used["start_at_trim"] = float(bool(start_at_trim))
            for name, value in constants.items():
                plant.set_value(name, value)
                constants_used[name] = float(value)
            u_start = []
            for name in ctrl_out:
                par = ctrl.vars.get(f"u0.{name}")
                src = par if par is not None else ctrl.vars[name]
                u_start.append(float(src.start) if src.start is not None
                               else float(plant.vars[name].start or 0.0))
            plant.set_real(ctrl_out, u_start)
            plant.set_real(exo, w(0.0))
            plant.call("fmi2EnterInitializationMode", plant.fmu.enterInitializationMode)
            trim = _plant_trim(plant) if start_at_trim else {}
            fed = [n for n in trim if n not in signals and n not in constants]
            plant.set_real(fed, [trim[n] for n in fed])
            plant.call("fmi2ExitInitializationMode", plant.fmu.exitInitializationMode)
            plant.initialised = True
            y_all = plant.get_real(plant_out)
            y_init = y_all[[plant_out.index(n) for n in ctrl_in]]

            ctrl.call("fmi2EnterInitializationMode", ctrl.fmu.enterInitializationMode)
            y0_names = [f"y0.{n}" for n in ctrl_in]
            has_y0 = all(n in ctrl.vars and ctrl.vars[n].causality == "parameter" for n in y0_names)
            if start_at_trim and has_y0:
                for n, name, value in zip(ctrl_in, y0_names, y_init):
                    design = float(ctrl.vars[name].start)
                    if abs(value - design) > 1e-6 * (1.0 + abs(design)):
                        messages.append(f"[handshake] plant initial {n} = {value:.9g} differs from "
                                        f"the controller design point {design:.9g}; y0 set to the "
                                        "plant value")
                ctrl.set_real(y0_names, y_init)
            elif start_at_trim:
                messages.append("[handshake] controller has no y0.* parameters: design point kept")
            u0_names = [f"u0.{n}" for n in ctrl_out]
            if start_at_trim and align_commands:
                if not all(n in ctrl.vars and ctrl.vars[n].causality == "parameter" for n in u0_names):
                    raise InputError("align_commands: the controller FMU has no u0.* parameters")
                aligned = [trim[n] for n in ctrl_out] if all(n in trim for n in ctrl_out) \
                    else plant.get_real(ctrl_out)
                ctrl.set_real(u0_names, aligned)
            ctrl.set_real(ctrl_in, y_init)
            ctrl.call("fmi2ExitInitializationMode", ctrl.fmu.exitInitializationMode)
            ctrl.initialised = True
            for name in [f"y0.{n}" for n in ctrl_in] + [f"u0.{n}" for n in ctrl_out]:
                if name in ctrl.vars and ctrl.vars[name].type == "Real":
                    operating_point[name] = float(ctrl.get_real([name])[0])
            u = ctrl.get_real(ctrl_out)
            plant.set_real(ctrl_out, u)
            flag = plant.get_boolean("diverged") if has_flag else False
        except StepFailed as exc:
            status = f"failed at initialisation: {exc}"
        else:
            record(0.0, y_all, u, w(0.0), flag)
            if flag:
                status = "diverged at t = 0 s: plant reports diverged = true after initialisation"
            elif interrupted():
                status = interrupt.interrupted_status(0.0)

        # ---- stepping (Gauss-Seidel) -----------------------------------------------
        k = 0
        exo_port, y_port, u_port = plant.port(exo), plant.port(plant_out), plant.port(ctrl_out)
        flag_port = plant.port(["diverged"] if has_flag else [], "Boolean")
        y_ctrl = [plant_out.index(n) for n in ctrl_in]
        ctrl_y_port, ctrl_u_port = ctrl.port(ctrl_in), ctrl.port(ctrl_out)
        while status == "completed" and k < n_steps:
            t0, t1 = k * step, (k + 1) * step
            try:
                exo_port.set(w(t0))
                plant.do_step(t0, step)
                y_all = y_port.get()
                flag = bool(flag_port.get()[0]) if has_flag else False
            except StepFailed as exc:
                status = f"diverged at t = {_fmt_t(t0)} s: {exc}"
                break
            w1 = w(t1)
            try:
                ctrl_y_port.set(y_all[y_ctrl])
                ctrl.do_step(t0, step)
                u = ctrl_u_port.get()
                u_port.set(u)
            except StepFailed as exc:
                record(t1, y_all, None, w1, flag)
                status = f"diverged at t = {_fmt_t(t1)} s: {exc}"
                break
            record(t1, y_all, u, w1, flag)
            k += 1
            if flag:
                status = f"diverged at t = {_fmt_t(t1)} s: plant reports diverged = true"
                break
            if interrupted():
                status = interrupt.interrupted_status(t1)
                break
            if progress is not None and progress(t1, t_end) is False:
                status = f"cancelled at t = {_fmt_t(t1)} s"
                break
    finally:
        if rows is not None:
            rows.close()
        for inst in (ctrl, plant):
            if inst is not None:
                inst.close()
    table = rows.array()
    dtype = np.dtype([(n, np.float64) for n in columns])
    data = np.zeros(len(table), dtype=dtype)
    for j, n in enumerate(columns):
        data[n] = table[:, j]
    return CosimResult(data=data, units=units, origin=origin, status=status, step=float(step),
                       t_end=float(t_end), operating_point=operating_point, parameters=constants_used,
                       messages=messages)
