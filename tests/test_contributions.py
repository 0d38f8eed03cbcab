"""Modal energy and nonlinear-coupling contributions (paper Tables 4-5)."""

import json

import numpy as np
import pytest

from flexase.cli import main
from flexase.errors import InputError
from flexase.analyses.contributions import energy_contributions, nonlinear_contributions
from flexase.dynamics.system import AeroelasticSystem
from flexase.dynamics.tensor_form import TensorSystem
from flexase.model import load_model
from flexase.structure import build_structure
from flexase.solvers.trim import trim


@pytest.fixture(scope="module")
def goland(models_dir):
    structure = build_structure(load_model(models_dir / "goland.toml"))
    modes = structure.intrinsic(12)
    return (TensorSystem(structure, modes, airspeed=120.0),
            AeroelasticSystem(structure, modes, airspeed=120.0))


def _deviations(system, x0, scale, count, seed):
    lay = system.layout
    rng = np.random.default_rng(seed)
    mask = np.arange(lay.size) < lay.qa.stop
    return x0 + scale * rng.normal(size=(count, lay.size)) * mask


def test_pairs_account_for_the_nodal_remainder(goland):
    """Every nonlinearity of the clamped wing without gravity is quadratic, so
    the pair terms (tensors) add up to the exact remainder of the right-hand
    side taken by the independent nodal path."""
    tensor, nodal = goland
    lay = tensor.layout
    x0 = _deviations(tensor, tensor.initial_state(), 0.01, 1, 0)[0]
    states = _deviations(tensor, x0, 0.05, 6, 1)
    u = np.zeros((6, tensor.n_inputs))
    w = np.zeros((6, len(tensor.gust_shapes)))
    t = np.linspace(0.0, 1.0, 6)
    rows = ["q1_1", "q1_3", "q2_2"]
    full = nonlinear_contributions(tensor, t, states, u, w, x0, u[0], rows, remainder_system=nodal)
    assert np.all(full.total_rms > 0)
    assert np.all(full.other_rms < 1e-10 * full.total_rms)
    assert lay.n_modes == 12 and len(full.pairs) > 100
    short = nonlinear_contributions(tensor, t, states, u, w, x0, u[0], rows, top=2, remainder_system=nodal)
    assert len(short.pairs) <= 2 * len(rows)
    np.testing.assert_allclose(short.total_rms, full.total_rms)
    assert np.all(short.other_rms > 1e-6 * short.total_rms)
    # Deviations twice as large: pair terms four times as large.
    double = nonlinear_contributions(tensor, t, x0 + 2 * (states - x0), u, w, x0, u[0], rows)
    np.testing.assert_allclose(double.total_rms, 4 * full.total_rms, rtol=1e-9)


def test_free_flight_remainder_with_gravity_and_flaps(models_dir):
    """Flying wing about its trim with flap changes: pairs, control terms and
    the gravity column account for the remainder (no gust)."""
    structure = build_structure(load_model(models_dir / "flying_wing.toml"))
    modes = structure.intrinsic(16, symmetric_only=True)
    nodal = AeroelasticSystem(structure, modes)
    tensor = TensorSystem(structure, modes)
    result = trim(nodal)
    lay = nodal.layout
    states = _deviations(nodal, result.state, 0.02, 4, 2)
    states[:, lay.quat] = result.state[lay.quat] + [[0.0, 0.0, 0.01 * k, 0.0] for k in range(4)]
    states[:, lay.quat] /= np.linalg.norm(states[:, lay.quat], axis=1, keepdims=True)
    u = np.tile(result.inputs, (4, 1))
    u[:, 0] += np.radians([0.0, 1.0, -2.0, 3.0])
    w = np.zeros((4, 0))
    table = nonlinear_contributions(tensor, np.arange(4.0), states, u, w, result.state, result.inputs,
                                    ["q1_2", "q1_3", "q1_7", "q2_7"], remainder_system=nodal)
    assert np.all(table.other_rms < 1e-9 * table.total_rms + 1e-14)
    gravity = table.rms[:, table.pairs.index("gravity")]
    assert gravity[0] > 0 and gravity[3] == 0.0  # gravity acts on q1 rates only
    assert any(p.startswith("flap_symmetric*") for p in table.pairs)


def test_energy_contributions_of_a_harmonic_motion(goland):
    """q1_j = a + b sin(w t) over whole periods: the r.m.s. of
    1/2 q^2 - 1/2 a^2 is sqrt(a^2 b^2 / 2 + 3 b^4 / 32)."""
    tensor, _ = goland
    lay = tensor.layout
    t = np.linspace(0.0, 2.0, 4001)
    x0 = tensor.initial_state()
    states = np.tile(x0, (len(t), 1))
    a, b = 0.3, 0.2
    x0[lay.q1][2] = a
    states[:, lay.q1.start + 2] = a + b * np.sin(2 * np.pi * t)
    states[:, lay.q2.start + 4] = b * np.sin(2 * np.pi * t)
    energy = energy_contributions(tensor, t, states, x0)
    assert energy.q1_rms_J[2] == pytest.approx(np.sqrt(a ** 2 * b ** 2 / 2 + 3 * b ** 4 / 32), rel=1e-6)
    assert energy.q2_rms_J[tensor.modes.elastic[4]] == pytest.approx(np.sqrt(3 * b ** 4 / 32), rel=1e-6)
    assert energy.q1_rms_J[0] == 0.0 and list(energy.mode_numbers[:3]) == [1, 2, 3]


def test_bad_arguments_are_named(goland):
    tensor, _ = goland
    x0 = tensor.initial_state()
    u, w = np.zeros((2, tensor.n_inputs)), np.zeros((2, 0))
    states = np.tile(x0, (2, 1))
    for bad, text in (("q3_1", "expected q1_<j>"), ("q1_99", "1 <= j <= 12")):
        with pytest.raises(ValueError, match=text):  # dynamics.system.state_index (helper DYN)
            nonlinear_contributions(tensor, [0.0, 1.0], states, u, w, x0, u[0], [bad])
    with pytest.raises(InputError, match="strictly increasing"):
        nonlinear_contributions(tensor, [1.0, 0.0], states, u, w, x0, u[0], ["q1_1"])
    with pytest.raises(InputError, match="states has shape"):
        nonlinear_contributions(tensor, [0.0, 1.0, 2.0], states, u, w, x0, u[0], ["q1_1"])
    with pytest.raises(InputError, match="gusts has shape"):
        nonlinear_contributions(tensor, [0.0, 1.0], states, u, np.zeros((1, 0)), x0, u[0], ["q1_1"])
    with pytest.raises(InputError, match="top = 0"):
        nonlinear_contributions(tensor, [0.0, 1.0], states, u, w, x0, u[0], ["q1_1"], top=0)
    with pytest.raises(InputError, match="states has shape"):
        energy_contributions(tensor, [0.0], states, x0)


def test_rates_of_q2_only_and_a_wing_without_aerodynamics(models_dir):
    structure = build_structure(load_model(models_dir / "goland.toml"))
    tensor = TensorSystem(structure, structure.intrinsic(6), aerodynamics=False)
    x0 = tensor.initial_state()
    states = _deviations(tensor, x0, 0.05, 3, 4)
    table = nonlinear_contributions(tensor, [0.0, 1.0, 2.0], states, np.zeros((3, tensor.n_inputs)),
                                    np.zeros((3, 0)), x0, np.zeros(tensor.n_inputs), ["q2_1", "q1_2"])
    assert np.all(table.total_rms > 0) and np.all(table.other_rms < 1e-10 * table.total_rms)
    only_q2 = nonlinear_contributions(tensor, [0.0, 1.0, 2.0], states, np.zeros((3, tensor.n_inputs)),
                                      np.zeros((3, 0)), x0, np.zeros(tensor.n_inputs), ["q2_1"])
    assert table.rows == ["q2_1", "q1_2"]  # the order asked for
    np.testing.assert_allclose(only_q2.total_rms, table.total_rms[:1])


def test_contributions_cli_on_a_darpa_gust(capsys, models_dir, tmp_path):
    """Paper Table 4: the forward and vertical rigid-body modes and the first
    bending mode carry the largest energy changes of the closed-loop gust
    response; the tables come out as JSON and CSV."""
    code = main(["contributions", str(models_dir / "flying_wing.toml"), "--n-modes", "16", "--t-end", "6",
                 "--step", "0.05", "--u-g-m-s", "1.0", "--top", "3", "--out", str(tmp_path), "--json",
                 "--window-s", "5", "--reading", "full"])
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["reading"] == "full" and out["window_s"] == pytest.approx(5.0) and out["t_end_s"] == pytest.approx(6.0)
    energy = out["energy"]
    q1_top = sorted(energy, key=lambda r: -r["q1_rms_J"])[:3]
    assert {2, 3} <= {r["mode"] for r in q1_top}
    q2_top = max((r for r in energy if r["q2_rms_J"] is not None), key=lambda r: r["q2_rms_J"])
    assert q2_top["mode"] == 7 and q2_top["type"] == "symmetric"
    table = out["nonlinear"]
    assert len(table["rows"]) == 4 and len(table["rms"][0]) == len(table["pairs"])
    for name in out["files"]:
        assert (tmp_path / name).stat().st_size > 0


def test_contributions_cli_errors(capsys, models_dir, tmp_path):
    assert main(["contributions", str(models_dir / "goland.toml"), "--controller", "x.npz"]) == 2
    assert "free-flying" in capsys.readouterr().err
    assert main(["contributions", str(models_dir / "flying_wing.toml"), "--controller",
                 str(tmp_path / "missing.npz")]) == 2
    assert "no such controller file" in capsys.readouterr().err
    assert main(["contributions", str(models_dir / "flying_wing.toml"), "--n-modes", "6"]) == 2
    assert "n_modes = 6: need 7" in capsys.readouterr().err


def test_a_response_that_stays_at_trim_has_no_contributions(goland):
    tensor, _ = goland
    x0 = tensor.initial_state()
    table = nonlinear_contributions(tensor, [0.0, 1.0], np.tile(x0, (2, 1)), np.zeros((2, tensor.n_inputs)),
                                    np.zeros((2, 0)), x0, np.zeros(tensor.n_inputs), ["q1_1", "q2_1"], top=3)
    assert table.pairs == [] and np.all(table.total_rms == 0.0) and np.all(table.other_rms == 0.0)


def test_the_three_readings_of_a_pair_on_a_steady_state(models_dir):
    """A state held at x1 away from the trim x0: the r.m.s. of a pair is the magnitude of
    its term, (G_jkl + G_jlk) d_k d_l with d = x1 - x0 (deviation), with q = x1 (full) and
    with q_k q_l - q0_k q0_l (increment), written out here from the tensors."""
    structure = build_structure(load_model(models_dir / "goland.toml"))
    tensor = TensorSystem(structure, structure.intrinsic(6), aerodynamics=False)
    lay = tensor.layout
    x0 = _deviations(tensor, tensor.initial_state(), 0.3, 1, 7)[0]
    x1 = _deviations(tensor, x0, 0.2, 1, 8)[0]
    states, u, w = np.tile(x1, (2, 1)), np.zeros((2, tensor.n_inputs)), np.zeros((2, 0))
    q1, q10 = x1[lay.q1], x0[lay.q1]
    q2, q20 = x1[lay.q2], x0[lay.q2]
    g1, g2, g3 = tensor.tensors.gamma1, tensor.tensors.gamma2, tensor.tensors.gamma3
    def largest(g, j, pairs):  # the pair (k, l) of the largest coupling of rate j
        return max(pairs, key=lambda kl: abs(g[j, kl[0], kl[1]]))

    n = lay.n_modes
    upper = [(k, m) for k in range(n) for m in range(k + 1, n)]
    k1, l1 = largest(g1 + np.swapaxes(g1, 1, 2), 1, upper)
    (k2, _) = largest(g2, 5, [(k, k) for k in range(n)])  # (Gamma1_jkk vanishes, and Gamma2_2kk here)
    k3, l3 = largest(g2 + np.swapaxes(g2, 1, 2), 1, upper)
    k4, l4 = largest(g3, 0, [(k, m) for k in range(n) for m in range(g3.shape[2])])
    expected = {  # (row, pair label) -> the term as a function of (q1, q2)
        ("q1_2", f"q1_{k1 + 1}*q1_{l1 + 1}"): lambda a, b: -(g1[1, k1, l1] + g1[1, l1, k1]) * a[k1] * a[l1],
        ("q1_6", f"q2_{k2 + 1}*q2_{k2 + 1}"): lambda a, b: -g2[5, k2, k2] * b[k2] ** 2,
        ("q1_2", f"q2_{k3 + 1}*q2_{l3 + 1}"): lambda a, b: -(g2[1, k3, l3] + g2[1, l3, k3]) * b[k3] * b[l3],
        ("q2_1", f"q1_{k4 + 1}*q2_{l4 + 1}"): lambda a, b: g3[0, k4, l4] * a[k4] * b[l4],
    }
    for reading, value in (("deviation", lambda f: f(q1 - q10, q2 - q20)), ("full", lambda f: f(q1, q2)),
                           ("increment", lambda f: f(q1, q2) - f(q10, q20))):
        table = nonlinear_contributions(tensor, [0.0, 1.0], states, u, w, x0, u[0], ["q1_2", "q1_6", "q2_1"],
                                        reading=reading)
        for (row, pair), term in expected.items():
            got = table.rms[table.rows.index(row), table.pairs.index(pair)]
            assert abs(value(term)) > 1e-8
            np.testing.assert_allclose(got, abs(value(term)), rtol=1e-10, err_msg=f"{reading} {row} {pair}")
    with pytest.raises(InputError, match="reading"):
        nonlinear_contributions(tensor, [0.0, 1.0], states, u, w, x0, u[0], ["q1_2"], reading="trim")


def test_contributions_reading_and_window_errors(capsys, models_dir):
    fw = str(models_dir / "flying_wing.toml")
    assert main(["contributions", fw, "--controller", "x.npz", "--t-end", "5", "--window-s", "6"]) == 2
    assert "window_s = 6.0: must lie in" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["contributions", fw, "--reading", "trim"])
    assert exc.value.code == 2


def test_only_the_deviation_reading_linearises(models_dir, monkeypatch):
    """The full and increment readings take every term from the tensors: they never form
    the Jacobian at the trim (the deviation reading subtracts it, once), and their numbers
    are those of the linearised path's own terms at the trim state (increment 0)."""
    structure = build_structure(load_model(models_dir / "flying_wing.toml"))
    modes = structure.intrinsic(10, symmetric_only=True)
    nodal, tensor = AeroelasticSystem(structure, modes), TensorSystem(structure, modes)
    result = trim(nodal)
    states = np.vstack([result.state, _deviations(nodal, result.state, 0.02, 2, 3)])
    u, w = np.tile(result.inputs, (3, 1)), np.zeros((3, 0))
    calls = []
    jacobian = nodal.jacobian
    monkeypatch.setattr(nodal, "jacobian", lambda *a, **k: calls.append(1) or jacobian(*a, **k))
    tables = {reading: nonlinear_contributions(tensor, [0.0, 1.0, 2.0], states, u, w, result.state, result.inputs,
                                               ["q1_2", "q2_7"], remainder_system=nodal, reading=reading)
              for reading in ("full", "increment")}
    assert calls == []
    nonlinear_contributions(tensor, [0.0, 1.0, 2.0], states, u, w, result.state, result.inputs, ["q1_2"],
                            remainder_system=nodal, reading="deviation")
    assert calls == [1]
    at_trim = {reading: nonlinear_contributions(tensor, [0.0], states[:1], u[:1], w[:1], result.state,
                                                result.inputs, ["q1_2", "q2_7"], reading=reading)
               for reading in ("full", "increment")}
    assert at_trim["increment"].total_rms.max() == 0.0
    assert at_trim["full"].total_rms.min() > 0.0
    assert tables["full"].total_rms.min() > 0.0


def test_named_pairs_are_listed_whatever_their_size(models_dir):
    """``pairs`` adds columns to the ``top`` ones: the same r.m.s. as in the full table, and
    ``other`` (one sample: |remainder - listed terms|) moves by at most the added term."""
    structure = build_structure(load_model(models_dir / "flying_wing.toml"))
    modes = structure.intrinsic(10, symmetric_only=True)
    tensor = TensorSystem(structure, modes)
    result = trim(AeroelasticSystem(structure, modes))
    x = _deviations(tensor, result.state, 0.02, 1, 5)
    u, w = result.inputs[None], np.zeros((1, 0))
    args = (tensor, [0.0], x, u, w, result.state, result.inputs, ["q1_3"])
    every = nonlinear_contributions(*args, reading="full")
    top1 = nonlinear_contributions(*args, top=1, reading="full")
    small = max((p for p in every.pairs if p not in top1.pairs), key=lambda p: every.rms[0, every.pairs.index(p)])
    named = nonlinear_contributions(*args, top=1, reading="full", pairs=[small])
    with pytest.raises(InputError, match="'q9_9\\*q9_9' is no pair"):
        nonlinear_contributions(*args, top=1, reading="full", pairs=[small, "q9_9*q9_9"])
    assert set(named.pairs) == {*top1.pairs, small}
    value = every.rms[0, every.pairs.index(small)]
    np.testing.assert_allclose(named.rms[0, named.pairs.index(small)], value, rtol=1e-12)
    moved = abs(named.other_rms[0] - top1.other_rms[0])
    assert 0.0 < moved <= value * (1 + 1e-12)
