"""The compiled TR-BDF2 step (flexase.dynamics.step_kernel) against the Python
step of flexase.dynamics.integrate on the numpy right-hand side (an independent
path: ``compiled=False``, no numba kernel at all): the condensed solve against
the solver object and a dense solve; plant runs through a flap step and a DARPA
gust (the gust carried into the kernel) and closed-loop runs (the controller in
the kernel) with the same states, outputs and right-hand-side, Newton and solve
counts; a step too long for Newton, where the compiled step declines and the
integrator halves, with the same result."""

import numpy as np
import pytest

import flexase.runtime.plant as plant_module
from flexase.params import Gust
from flexase.dynamics import compiled
from flexase.dynamics.integrate import integrate
from flexase.dynamics.iteration_matrix import condensed_solver
from flexase.dynamics.kernel_cache import load
from flexase.dynamics.measurements import MeasurementSet
from flexase.dynamics.system import AeroelasticSystem

pytest.importorskip("numba")


def _matrix(n, start, stop, rng, one_per_row):
    """n x n with a diagonal block start:stop and sparse couplings to the others."""
    m = np.eye(n) + 0.3 * rng.normal(size=(n, n))
    m[start:stop, start:stop] = np.diag(1.0 + rng.random(stop - start))
    keep = np.r_[0:start, stop:n]
    coupling = rng.normal(size=(stop - start, len(keep)))
    if one_per_row:  # each lag state driven by one kept state
        coupling *= np.eye(stop - start, len(keep), k=1) != 0.0
    else:
        coupling[:, ::3] = 0.0
    m[start:stop][:, keep] = coupling
    m[keep[::2], start:stop] = 0.0  # the lag states act on every other kept state only
    return m


@pytest.mark.parametrize("one_per_row", [True, False])
def test_compiled_condensed_solve_matches(one_per_row):
    rng = np.random.default_rng(3)
    n, start, stop = 40, 12, 30
    m = _matrix(n, start, stop, rng, one_per_row)
    solver = condensed_solver(m, slice(start, stop))
    assert solver is not None and solver.sparse == one_per_row
    assert len(solver.rows) and solver.rows[-1] - solver.rows[0] + 1 > len(solver.rows)  # a gather, not a slice
    r = rng.normal(size=n)
    z = load().step.condensed_solve(r, *solver.arrays)
    assert np.abs(z - solver(r)).max() <= 1e-14 * np.abs(z).max()
    assert np.abs(m @ z - r).max() <= 1e-12 * np.abs(r).max()


def _plant_run(models_dir, n_modes, compiled_step, monkeypatch):
    """40 steps of 0.01 s from the trim: +1 deg flap, a DARPA gust of 0.2 s from t = 0.1 s."""
    used = {"made": 0, "taken": 0}
    real = compiled.fast_step

    def counting(*args, **kwargs):
        step = real(*args, **kwargs) if compiled_step else None
        if step is None:
            return None
        used["made"] += 1

        def counted(*a):
            out = step(*a)
            used["taken"] += out is not None
            return out
        return counted

    monkeypatch.setattr(plant_module, "fast_step", counting)
    plant = plant_module.AircraftPlant(models_dir / "flying_wing.toml", n_modes=n_modes,
                                       gust=Gust(u_g_m_s=1.0, t_g_s=0.2, gust_start_s=0.1))
    if not compiled_step:  # the reference: the numpy path throughout (rhs, gust field, measurements)
        numpy_system = AeroelasticSystem(plant.structure, plant.system.modes, gust_shapes=plant.system.gust_shapes,
                                         compiled=False)
        plant.system, plant.measurements = numpy_system, MeasurementSet(numpy_system)
    plant.initialize(start_at_trim=True)
    plant.set_input("flap_symmetric_deg", plant.inputs["flap_symmetric_deg"] + 1.0)
    states, outputs = [], []
    for k in range(40):
        assert plant.do_step(0.01 * k, 0.01), plant.message
        states.append(plant.x.copy())
        outputs.append([plant.outputs()[name] for name in plant.output_names])
    return np.array(states), np.array(outputs), dict(plant.statistics), used


@pytest.mark.parametrize("n_modes", [16, 60])
def test_plant_steps_match_the_python_steps(models_dir, n_modes, monkeypatch):
    fast = _plant_run(models_dir, n_modes, True, monkeypatch)
    slow = _plant_run(models_dir, n_modes, False, monkeypatch)
    assert slow[3]["made"] == 0 and fast[3]["made"] == 40
    assert fast[3]["taken"] == 40  # the steps in the gust too
    assert np.abs(fast[0] - fast[0][0]).max() > 1e-3  # the aircraft responds
    assert np.abs(fast[0] - slow[0]).max() <= 1e-10 * np.abs(slow[0]).max()
    assert np.abs(fast[1] - slow[1]).max() <= 1e-10 * np.abs(slow[1]).max()
    assert fast[2] == slow[2]  # steps, right-hand sides, Jacobians, factorisations, solves


@pytest.mark.parametrize("n_modes", [16, 60])
def test_closed_loop_gust_matches_the_numpy_loop(models_dir, controller16, n_modes):
    """The shipped-design controller (16-mode design) closing the 16- and 60-mode plant
    through a DARPA gust of 2 m/s, 0.5 s: the compiled loop (controller states and
    measurements in the kernel, gust at the stage times) against ClosedLoop's Python
    rhs and Jacobian on a numpy system, from the same trim."""
    from flexase.analyses.design import darpa_gust_loop
    from flexase.aero.gust import darpa_intensity
    from flexase.synthesis.closed_loop import ClosedLoop

    loop, _ = darpa_gust_loop(models_dir / "flying_wing.toml", controller16, n_modes=n_modes)
    s = loop.system
    numpy_system = AeroelasticSystem(s.structure, s.modes, gust_shapes=s.gust_shapes, compiled=False)
    reference = ClosedLoop(numpy_system, loop.x_trim, loop.u_trim, loop.controller, align_operating_point=False)
    assert loop.fast_step() is not None and reference.fast_step() is None
    taken = {"n": 0}
    real = loop.fast_step

    def counting(gust=None):
        step = real(gust)

        def counted(*a):
            out = step(*a)
            taken["n"] += out is not None
            return out
        return counted

    loop.fast_step = counting
    runs = [c.simulate(1.0, 0.01, gust=lambda t: [darpa_intensity(t, 0.5, 2.0)]) for c in (loop, reference)]
    assert taken["n"] == 100
    fast, slow = (r.integration for r in runs)
    assert fast.status == slow.status == "completed"
    assert np.abs(slow.x - slow.x[0]).max() > 1e-3
    assert np.abs(fast.x - slow.x).max() <= 1e-10 * np.abs(slow.x).max()
    assert np.abs(runs[0].commands - runs[1].commands).max() <= 1e-10 * np.abs(runs[1].commands).max()
    for i in (0, 50, -1):  # the result's commands, from its outputs, are those of ClosedLoop.commands
        x, z, _ = loop._split(fast.x[i])
        assert np.array_equal(runs[0].commands[i], loop.commands(x, z))
        assert np.array_equal(runs[0].outputs[i], loop.measure(x))
    for key in ("n_steps", "n_newton_iters", "n_solves", "n_jacobian_evals", "n_factorisations"):
        assert getattr(fast, key) == getattr(slow, key), key
    assert fast.n_rhs_evals == slow.n_rhs_evals + 1  # the kernel's rate at the last state, which Python skips


def test_failing_step_is_declined_and_halved(flying_wing):
    """A 2 s step from a 5 deg flap offset: Newton fails on the whole step (the compiled
    step declines), the integrator halves it; the same run as without the compiled step."""
    from flexase.solvers.trim import trim

    modes = flying_wing.intrinsic(16, symmetric_only=True)
    system = AeroelasticSystem(flying_wing, modes, compiled=True)
    result = trim(system)
    u = result.inputs.copy()
    u[0] += np.radians(5.0)
    calls = {"taken": 0, "declined": 0}
    step = compiled.fast_step(system, u)

    def counted(*a):
        out = step(*a)
        calls["taken" if out is not None else "declined"] += 1
        return out

    runs = [integrate(lambda t, x: system.rhs(x, u), lambda t, x: system.jacobian(x, u)[0], (0.0, 2.0),
                      result.state, 2.0, condense=system.layout.qa, fast_step=fast) for fast in (counted, None)]
    assert calls["declined"] >= 1 and calls["taken"] >= 2
    assert runs[0].n_rejected >= 1 and runs[0].status == runs[1].status
    assert np.abs(runs[0].x - runs[1].x).max() <= 1e-12 * np.abs(runs[1].x).max()
    for key in ("n_steps", "n_rhs_evals", "n_newton_iters", "n_solves", "n_jacobian_evals", "n_factorisations",
                "n_rejected"):
        assert getattr(runs[0], key) == getattr(runs[1], key), key


def _held_then_changed(plant, drop_rate):
    """30 doSteps through a DARPA gust: flap held, then changed at steps 12 and 20 (a lost
    bet on held inputs each time); ``drop_rate`` forgets the carried rate before each."""
    flap = plant.inputs["flap_symmetric_deg"]
    states = []
    for k in range(30):
        if k in (12, 20):
            flap += 0.5
            plant.set_input("flap_symmetric_deg", flap)
        if drop_rate:
            plant._jacobian_cache.pop("rate", None)
        assert plant.do_step(plant.time, 0.01), plant.message
        states.append(plant.x.copy())
    return np.array(states)


def test_carried_rate_is_the_evaluated_one(models_dir):
    """The rate a doStep with held inputs leaves for the next one (the compiled step's
    rate at its end) against evaluating it afresh at the next doStep: bit-identical
    states; the lost bets (inputs changed after a held stretch) cost one rhs each."""
    plants = []
    for drop in (False, True):
        plant = plant_module.AircraftPlant(models_dir / "flying_wing.toml", n_modes=16,
                                           gust=Gust(u_g_m_s=1.0, t_g_s=0.5, gust_start_s=0.05))
        plant.initialize(start_at_trim=True)
        plants.append((plant, _held_then_changed(plant, drop)))
    (carried, x_carried), (fresh, x_fresh) = plants
    assert np.abs(x_carried - x_carried[0]).max() > 1e-4
    assert np.array_equal(x_carried, x_fresh)
    # steps 1-11, 13-19 and 21-29 bet on held inputs (27 rates at their ends); the next
    # doStep uses the rate of each but those of 11 and 19 (lost bets) and 29 (no next step)
    used = 11 + 7 + 9 - 3
    assert carried.statistics["rhs_evaluations"] == fresh.statistics["rhs_evaluations"] - used
    for key in ("steps", "jacobians", "factorisations", "solves"):
        assert carried.statistics[key] == fresh.statistics[key], key


def test_envelope_takes_the_gust_amplitudes_of_the_rate(models_dir):
    """With a gust acting, the rate at a step's end leaves q1g w at the new state for the
    envelope check there: bitwise the deformed-shape kernel's own (state_gust_amplitudes)."""
    plant = plant_module.AircraftPlant(models_dir / "flying_wing.toml", n_modes=16,
                                       gust=Gust(u_g_m_s=1.0, t_g_s=0.5))
    plant.initialize(start_at_trim=True)
    for _ in range(10):
        assert plant.do_step(plant.time, 0.01), plant.message
    system = plant.system
    w = np.array([plant.gust_intensity(plant.time)])
    assert w[0] != 0.0
    left = compiled._LAST_GUST[system]
    assert np.array_equal(left[0], plant.x) and np.array_equal(left[1], w)
    compiled._LAST_GUST.pop(system)
    fresh = compiled.gust_amplitudes(system, plant.x, w)  # now by the shape kernel
    assert np.abs(fresh).max() > 1e-3 and np.array_equal(fresh, left[2])
