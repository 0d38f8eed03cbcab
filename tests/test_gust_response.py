"""Closed-loop gust responses per unit strength against the linearised loop
(paper Fig. 14-17, 20)."""

import csv
import json

import numpy as np
import pytest

from flexase.cli import main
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
    response grow in proportion to u_g (0.02 -> 0.1 m/s: 5x, within 3%)."""
    closed, _ = loop
    names, units, (tiny, small, larger) = gust_responses(closed, [0.01, 0.02, 0.1], 1.0, 8.0, 0.02,
                                                         states=["q1_2", "q2_7"])
    assert names[-2:] == ["q1_2", "q2_7"] and len(units) == len(names)
    assert all(r.status == "completed" for r in (tiny, small, larger))
    assert tiny.nonlinearity.max() < 0.01
    ratio = larger.nonlinearity / small.nonlinearity
    big = larger.nonlinearity > 1e-3  # channels with a measurable departure
    assert big.any()
    np.testing.assert_allclose(ratio[big], 5.0, rtol=0.03)  # measured 4.97-5.00


def test_state_names_are_checked(loop):
    closed, _ = loop
    lay = closed.system.layout
    assert closed.system.state_index("q1_1") == 0
    assert closed.system.state_index("q2_7") == lay.q2.start  # the first elastic mode
    for bad, text in (("q2_1", "rigid-body mode"), ("q1_99", "1 <= j <= 16"), ("x", "expected q1_")):
        with pytest.raises(ValueError, match=text):
            closed.system.state_index(bad)
    with pytest.raises(ValueError, match="non-zero"):
        gust_responses(closed, [0.0], 1.0, 1.0, 0.1)


def test_gust_response_cli(capsys, models_dir, loop, tmp_path):
    _, controller = loop
    code = main(["gust-response", str(models_dir / "flying_wing.toml"), "--controller", str(controller),
                 "--n-modes", str(MODES), "--ug", "0.5", "2", "--t-end", "3", "--step", "0.05",
                 "--out", str(tmp_path), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [c["u_g_m_s"] for c in out["cases"]] == [0.5, 2.0]
    assert out["channels"][:4] == ["v2_mid", "v3_mid", "M2_mid", "Psi1_mid"]
    rows = list(csv.reader(open(tmp_path / "gust_response.csv")))
    assert len(rows[0]) == 2 + 2 * len(out["channels"]) and len(rows) == 1 + 2 * 61
    assert (tmp_path / "gust_response.png").stat().st_size > 0
    assert main(["gust-response", str(models_dir / "flying_wing.toml"), "--ug", "0"]) == 2
    assert "non-zero" in capsys.readouterr().err
