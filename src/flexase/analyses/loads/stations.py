"""Load stations: the model's internal force and moment measurements, grouped by node set.

Every ``[[measurement]]`` of a model file whose quantity is one of ``f1 f2 f3`` [N] or
``M1 M2 M3`` [N m] (internal resultants, local deformed frame: b1 along the beam, b2
forward, b3 up; :mod:`flexase.dynamics.measurements`) is a monitored load; the loads on
one node set form a *station*.  A loads spec may add stations
(:func:`with_extra_stations`): a node of a beam and the quantities to monitor there, added
to the model as node sets and measurements named ``<station>_<quantity>``.

The loads are linear in the modal forces q2, so a station's time history is one matrix
product of the q2 history (:class:`LoadOperator`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from flexase.errors import InputError
from flexase.model import Measurement, Model, NodeRef

__all__ = ["LOAD_QUANTITIES", "LoadOperator", "Station", "stations_of", "with_extra_stations"]

LOAD_QUANTITIES = ("f1", "f2", "f3", "M1", "M2", "M3")
"""The measurement quantities that are loads."""
UNITS = {"f1": "N", "f2": "N", "f3": "N", "M1": "N.m", "M2": "N.m", "M3": "N.m"}


@dataclass(frozen=True)
class Station:
    """One load station.

    Attributes
    ----------
    name : str
        The node set's name.
    loads : tuple of str
        Measurement names of its loads, in model order.
    quantities : tuple of str
        Their quantities (``"M2"``...), same order.
    y_m : float
        Mean spanwise coordinate of the node set's undeformed nodes [m].
    """

    name: str
    loads: tuple
    quantities: tuple
    y_m: float


def stations_of(model: Model, names=None) -> tuple[Station, ...]:
    """The load stations of ``model`` (all of them, or those named in ``names``, in that order).

    Raises
    ------
    InputError
        A name in ``names`` that is no station (the message lists the stations); a model
        without load measurements.
    """
    groups: dict[str, list] = {}
    for m in model.measurements:
        if m.quantity in LOAD_QUANTITIES:
            groups.setdefault(m.node_set, []).append(m)
    if not groups:
        raise InputError(f"{model.name}: no load measurements (f1-f3, M1-M3): no load station")
    out = {}
    for name, ms in groups.items():
        y = float(np.mean([model.node_position(r)[1] for r in model.node_sets[name]]))
        out[name] = Station(name, tuple(m.name for m in ms), tuple(m.quantity for m in ms), y)
    if names is None:
        return tuple(out.values())
    unknown = [n for n in names if n not in out]
    if unknown:
        raise InputError(f"stations: {unknown} not load stations of {model.name} (stations: {sorted(out)})")
    return tuple(out[n] for n in names)


def with_extra_stations(model: Model, extra) -> Model:
    """``model`` with the stations ``extra`` added: each a dict ``name``, ``beam``,
    ``index`` (node of the beam, negative from its end) and ``quantities`` (a subset of
    :data:`LOAD_QUANTITIES`); each becomes node set ``name`` and measurements
    ``<name>_<quantity>``.

    Raises
    ------
    InputError
        A missing or unknown key, an unknown beam, an index outside the beam, a quantity
        that is not a load, a name already a node set or measurement (the key named).
    """
    node_sets = dict(model.node_sets)
    measurements = list(model.measurements)
    taken = {m.name for m in measurements}
    beams = {b.name: b for b in model.beams}
    for i, entry in enumerate(extra):
        where = f"station[{i}]"
        if not isinstance(entry, dict):
            raise InputError(f"{where}: expected a table, got {type(entry).__name__}")
        unknown = sorted(set(entry) - {"name", "beam", "index", "quantities"})
        if unknown:
            raise InputError(f"{where}: unknown keys {unknown} (keys: name, beam, index, quantities)")
        missing = [k for k in ("name", "beam", "index") if k not in entry]
        if missing:
            raise InputError(f"{where}.{missing[0]}: missing")
        name = entry["name"]
        if not isinstance(name, str) or not name:
            raise InputError(f"{where}.name = {name!r}: expected a non-empty string")
        if name in node_sets:
            raise InputError(f"{where}.name = {name!r}: already a node set of {model.name}")
        beam = beams.get(entry["beam"])
        if beam is None:
            raise InputError(f"{where}.beam = {entry['beam']!r}: no such beam (beams: {sorted(beams)})")
        index = entry["index"]
        if isinstance(index, bool) or not isinstance(index, int) or not -beam.n_nodes <= index < beam.n_nodes:
            raise InputError(f"{where}.index = {index!r}: expected an integer node of beam {beam.name!r} "
                             f"(-{beam.n_nodes}..{beam.n_nodes - 1})")
        quantities = entry.get("quantities", ["M1", "M2", "M3"])
        if not isinstance(quantities, list) or not quantities or any(q not in LOAD_QUANTITIES for q in quantities):
            raise InputError(f"{where}.quantities = {quantities!r}: expected a list of {LOAD_QUANTITIES}")
        node_sets[name] = (NodeRef(beam=beam.name, index=index % beam.n_nodes),)
        for q in quantities:
            label = f"{name}_{q}"
            if label in taken:
                raise InputError(f"{where}: measurement {label!r} already exists")
            taken.add(label)
            measurements.append(Measurement(label, name, q))
    return dataclasses.replace(model, node_sets=node_sets, measurements=tuple(measurements))


class LoadOperator:
    """The loads of ``stations`` as rows on the modal forces q2 of ``system``.

    Attributes
    ----------
    names : list of str
        Load (measurement) names, station by station.
    quantities, units : list of str
    station_of : list of str
        The station of each load.
    rows : ndarray, shape (n_loads, n_elastic)
        ``loads = rows @ q2`` [N, N m].

    Raises
    ------
    flexase.dynamics.measurements.MeasurementError
        A station node on no beam element.
    """

    def __init__(self, system, stations):
        from flexase.dynamics.measurements import nodal_resultant_operator

        model = system.structure.model
        mesh = system.structure.mesh
        by_name = {m.name: m for m in model.measurements}
        rows, self.names, self.quantities, self.station_of = [], [], [], []
        for st in stations:
            nodes = mesh.nodes(model.node_sets[st.name])
            ops = [nodal_resultant_operator(system, int(n), what=f"station {st.name!r}") for n in nodes]
            for load, q in zip(st.loads, st.quantities):
                c = LOAD_QUANTITIES.index(by_name[load].quantity)
                rows.append(np.mean([op[c] for op in ops], axis=0))
                self.names.append(load)
                self.quantities.append(q)
                self.station_of.append(st.name)
        self.units = [UNITS[q] for q in self.quantities]
        self.rows = np.array(rows).reshape(len(rows), system.layout.n_elastic)
        self._q2 = system.layout.q2

    def history(self, states: np.ndarray) -> np.ndarray:
        """Loads (m, n_loads) [N, N m] of plant states (m, size)."""
        return np.asarray(states)[:, self._q2] @ self.rows.T

    def linear_rows(self, n_states: int) -> np.ndarray:
        """The rows (n_loads, n_states) on a linearised loop's states, whose first states are
        the plant's ``[q1, q2, qa, ...]`` (:meth:`flexase.synthesis.closed_loop.ClosedLoop.
        linearised`): the loads are linear in q2, so exact."""
        out = np.zeros((len(self.names), n_states))
        out[:, self._q2] = self.rows
        return out
