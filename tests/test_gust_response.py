"""Closed-loop gust responses per unit strength against the linearised loop
(paper Fig. 14-17, 20)."""

import csv
import json

import numpy as np
import pytest

from flexase.cli import main
from flexase.errors import InputError
from flexase.analyses.gust_response import gust_responses
from flexase.analyses.design import darpa_gust_loop

MODES = 16


@pytest.fixture(scope="module")
def loop(models_dir, controller16):
    return darpa_gust_loop(models_dir / "flying_wing.toml", controller16, n_modes=MODES)


def test_small_gusts_follow_the_linear_loop_and_depart_in_proportion(loop):
    """Two independent paths, the nonlinear closed loop and the linearised
    one: a 0.01 m/s gust agrees with the linear response to 1% in every
    channel; the quadratic couplings make the departure of the normalised
    response grow in proportion to u_g (0.02 -> 0.1 m/s: 5x, within 3%).  The step resolves
    the controller's fastest modes (~77 rad/s); at 0.02 s TR-BDF2's damping of them leaves
    a floor of ~1e-3 in the departures of v3 and M2, which the controller keeps small."""
    closed, _ = loop
    names, units, (tiny, small, larger) = gust_responses(closed, [0.01, 0.02, 0.1], 1.0, 5.0, 0.01,
                                                         states=["q1_2", "q2_7"])
    assert names[-2:] == ["q1_2", "q2_7"] and len(units) == len(names)
    assert all(r.status == "completed" for r in (tiny, small, larger))
    assert tiny.nonlinearity.max() < 0.01
    ratio = larger.nonlinearity / small.nonlinearity
    big = larger.nonlinearity > 1e-3  # channels with a measurable departure
    assert big.any()
    np.testing.assert_allclose(ratio[big], 5.0, rtol=0.03)  # measured 4.96-5.02


def test_state_names_are_checked(loop):
    closed, _ = loop
    lay = closed.system.layout
    assert closed.system.state_index("q1_1") == 0
    assert closed.system.state_index("q2_7") == lay.q2.start  # the first elastic mode
    for bad, text in (("q2_1", "rigid-body mode"), ("q1_99", "1 <= j <= 16"), ("x", "expected q1_")):
        with pytest.raises(ValueError, match=text):  # dynamics.system.state_index (helper DYN)
            closed.system.state_index(bad)
    with pytest.raises(InputError, match="non-zero"):
        gust_responses(closed, [0.0], 1.0, 1.0, 0.1)


def test_gust_response_cli(capsys, models_dir, loop, tmp_path):
    _, controller = loop
    code = main(["gust-response", str(models_dir / "flying_wing.toml"), "--controller", str(controller),
                 "--n-modes", str(MODES), "--u-g-m-s", "0.5", "2", "--t-end", "3", "--step", "0.05",
                 "--out", str(tmp_path), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [c["u_g_m_s"] for c in out["cases"]] == [0.5, 2.0]
    assert out["channels"][:4] == ["v2_mid", "v3_mid", "M2_mid", "Psi1_mid"]
    rows = list(csv.reader(open(tmp_path / "gust_response.csv")))
    assert len(rows[0]) == 2 + 2 * len(out["channels"]) and len(rows) == 1 + 2 * 61
    assert (tmp_path / "gust_response.png").stat().st_size > 0
    assert main(["gust-response", str(models_dir / "flying_wing.toml"), "--u-g-m-s", "0"]) == 2
    assert "non-zero" in capsys.readouterr().err


def test_a_gust_beyond_the_range_of_validity_ends_the_closed_loop(loop):
    """The in-process closed loop shares the plant's range of validity: a 50 m/s DARPA
    gust is stopped when a strip passes 15 deg, the steps before it kept; without the
    envelope the loop goes on."""
    from flexase.aero.gust import darpa_intensity
    from flexase.dynamics.envelope import OUTSIDE

    closed, _ = loop
    gust = lambda t: [darpa_intensity(t, 1.0, 50.0)]  # noqa: E731
    sim = closed.simulate(2.0, 0.02, gust=gust)
    run = sim.integration
    assert not run.success and OUTSIDE in run.status and "angle of attack" in run.status
    assert run.t[-1] < 0.5 and len(sim.outputs) == len(run.t)
    free = closed.simulate(run.t[-1] + 0.1, 0.02, gust=gust, envelope=None)
    assert free.integration.success and len(free.t) > len(run.t)


def test_ctrl_c_keeps_the_computed_strengths(loop, capsys, models_dir, tmp_path, monkeypatch):
    """An interruption stops the current strength's run and skips the others: the cases run
    are written and reported, exit status 130."""
    import flexase.analyses.gust_response as module
    from flexase.io import interrupt

    _, controller = loop
    real = module.gust_responses

    def interrupted_after_the_first(loop_, u_g_m_s, *args):
        flag = args[-1]
        flag.requested = True  # as a Ctrl-C during the first run does
        return real(loop_, u_g_m_s, *args)

    monkeypatch.setattr(module, "gust_responses", interrupted_after_the_first)
    code = main(["gust-response", str(models_dir / "flying_wing.toml"), "--controller", str(controller),
                 "--n-modes", str(MODES), "--u-g-m-s", "0.5", "2", "--t-end", "1", "--step", "0.05",
                 "--out", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 130 and len(out["cases"]) == 1
    assert out["cases"][0]["status"] == interrupt.interrupted_status(0.0)
    assert (tmp_path / "gust_response.csv").stat().st_size > 0
