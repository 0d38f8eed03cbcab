"""The plant's one-step doStep (flexase.dynamics.carried_step) against ``integrate`` taking
the same steps: its orchestration of the compiled step (start rate, input predictors,
bounds, envelope, cache, counters) is its own, so a plant with it and one without it must
agree bit for bit, and where it declines ``integrate`` must take over unchanged."""

from __future__ import annotations

import numpy as np
import pytest

import flexase.runtime.plant as plant_module
from flexase.dynamics import carried_step as carried_module
from flexase.dynamics.kernel_cache import load
from flexase.params import Gust

pytestmark = pytest.mark.skipif(plant_module.fast_step is None, reason="never: the kernels ship with flexase")


def _run(models_dir, n_modes, use_carried, monkeypatch, gust, steps):
    """``steps`` doSteps from the trim: the flap moved before most (a closed loop's
    commands), held for some (the bets of a held input), one half-size step at k = 15."""
    taken = {"taken": 0, "declined": 0, "own rate": 0, "given shape": 0}
    real = carried_module.carried_step

    def counting(*args, **kwargs):
        x1 = real(*args, **kwargs) if use_carried else None
        taken["taken" if x1 is not None else "declined"] += 1
        return x1

    real_fast = plant_module.fast_step
    slow_at = {30}  # doSteps whose Newton contraction is reported as 0.5: the Jacobian is refreshed after

    def fast_step(*args, **kwargs):
        step = real_fast(*args, **kwargs)
        slow = plant.statistics["steps"] in slow_at

        def reported(*a):
            out = step(*a)
            return out if out is None or not slow else (out[0], 0.5, *out[2:])
        return reported

    kernels = load().step
    real_kernel = kernels.trbdf2_step

    def kernel(*args):  # which start rates the compiled step evaluated itself, and on a given shape
        taken["own rate"] += args[1].shape[0] == 0
        taken["given shape"] += args[-1][0].shape[0] > 0
        return real_kernel(*args)

    monkeypatch.setattr(kernels, "trbdf2_step", kernel)
    monkeypatch.setattr(plant_module, "carried_step", counting)
    monkeypatch.setattr(plant_module, "fast_step", fast_step)
    plant = plant_module.AircraftPlant(models_dir / "flying_wing.toml", n_modes=n_modes, gust=gust)
    plant.initialize(start_at_trim=True)
    flap = plant.inputs["flap_symmetric_deg"]
    states, outputs, ok = [], [], True
    for k in range(steps):
        if k % 7 not in (3, 4):
            flap += 0.2 * np.sin(0.4 * k)
            plant.set_input("flap_symmetric_deg", flap)
        ok = plant.do_step(plant.time, 0.005 if k == 15 else 0.01)
        states.append(plant.x.copy())
        outputs.append([plant.outputs()[name] for name in plant.output_names])
        if not ok:
            break
    return np.array(states), np.array(outputs), dict(plant.statistics), taken, (ok, plant.message, plant.time)


@pytest.mark.parametrize("n_modes", [16, 60])
def test_carried_steps_are_the_integrators_own(models_dir, n_modes, monkeypatch):
    """40 doSteps through a DARPA gust, the flap moving, one Jacobian refresh: the same
    states, outputs and counters, to the bit, with and without the one-step path; it takes
    most steps."""
    gust = Gust(u_g_m_s=1.0, t_g_s=0.2, gust_start_s=0.05)
    fast = _run(models_dir, n_modes, True, monkeypatch, gust, 40)
    slow = _run(models_dir, n_modes, False, monkeypatch, gust, 40)
    assert fast[4][0] and slow[4][0], (fast[4], slow[4])
    assert np.abs(fast[0] - fast[0][0]).max() > 1e-4  # the aircraft responds
    assert np.array_equal(fast[0], slow[0])
    assert np.array_equal(fast[1], slow[1])
    assert fast[2] == slow[2]  # steps, right-hand sides, Jacobians, factorisations, solves
    assert fast[2]["jacobians"] == 2  # the one of the first step, the one after the slow contraction
    # declined: the first step (no Jacobian yet), the half step and the one after it (another
    # factorisation each), the first with the gust moving (its input derivative is not known)
    assert slow[3]["taken"] == 0 and fast[3]["taken"] >= 40 - 6, fast[3]
    # the flap moves at 30 of the 40 steps: those start without a carried rate; through the
    # gust (0.05-0.25 s) they take the deformed shape of the envelope's gust term at their start
    assert fast[3]["own rate"] >= 20 and fast[3]["given shape"] >= 10, fast[3]


def test_a_step_leaving_the_envelope_is_left_to_the_integrator(models_dir, monkeypatch):
    """A 20 m/s downward gust takes the wing beyond 15 deg within a few steps: the step that
    leaves the envelope is declined, and the plant fails there as without the one-step path
    (same state, time and message)."""
    gust = Gust(u_g_m_s=-20.0, t_g_s=0.5)
    fast = _run(models_dir, 16, True, monkeypatch, gust, 100)
    slow = _run(models_dir, 16, False, monkeypatch, gust, 100)
    assert not fast[4][0] and "outside the model's range of validity" in fast[4][1]
    assert fast[4] == slow[4]
    assert np.array_equal(fast[0], slow[0])
    assert fast[2] == slow[2]
    assert fast[3]["taken"] >= 1 and fast[3]["declined"] >= 2  # the first step and the failing one
