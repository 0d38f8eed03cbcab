"""The loads process (flexase.analyses.loads): stations, correlated loads, tuned gusts,
the worst-case search and the linear PSD answer."""

import math

import numpy as np
import pytest

from flexase.analyses.loads.monitor import case_loads, flat_columns
from flexase.analyses.loads.runner import build_plant, run_case, run_cases
from flexase.analyses.loads.spectral import covariance_loads, linear_load_system, spectral_loads
from flexase.analyses.loads.stations import stations_of, with_extra_stations
from flexase.analyses.loads.tuned import TunedGustFamily, worst_case_search
from flexase.errors import InputError
from flexase.model import load_model

MODES = 16
EXTRA = [{"name": f"s{i}", "beam": "wing", "index": i, "quantities": ["f3", "M1", "M2", "M3"]} for i in (70, 90, 110)]


@pytest.fixture(scope="module")
def plant(models_dir, controller16):
    return build_plant(models_dir / "flying_wing.toml", controller=controller16, n_modes=MODES, extra_stations=EXTRA)


def test_stations_group_the_load_measurements(models_dir):
    model = with_extra_stations(load_model(models_dir / "flying_wing.toml"), EXTRA)
    stations = stations_of(model)
    assert [s.name for s in stations] == ["midspan", "s70", "s90", "s110"]
    assert stations[0].loads == ("M2_mid",)  # v2_mid, v3_mid, Psi1_mid are not loads
    assert stations[1].quantities == ("f3", "M1", "M2", "M3")
    assert stations[0].y_m == pytest.approx(0.0, abs=1e-9) and stations[3].y_m < stations[1].y_m < 0
    with pytest.raises(InputError, match=r"stations: \['nowhere'\]"):
        stations_of(model, ["nowhere"])


@pytest.mark.parametrize("entry, key", [
    ({"name": "a", "beam": "tail", "index": 3}, "beam"),
    ({"name": "a", "beam": "wing", "index": 500}, "index"),
    ({"name": "a", "beam": "wing", "index": 3, "quantities": ["v3"]}, "quantities"),
    ({"name": "midspan", "beam": "wing", "index": 3}, "name"),
    ({"name": "a", "beam": "wing", "index": 3, "where": 1}, "unknown keys"),
    ({"beam": "wing", "index": 3}, "name"),
])
def test_bad_extra_stations_are_named(models_dir, entry, key):
    with pytest.raises(InputError, match=key):
        with_extra_stations(load_model(models_dir / "flying_wing.toml"), [entry])


def test_load_operator_matches_the_measurements(plant):
    """The stations' plumbing (node sets, averaging, order): the operator's rows on q2 and
    MeasurementSet.evaluate of the same model, both built on nodal_resultant_operator; the
    independent check is the equilibrium test below."""
    from flexase.dynamics.measurements import MeasurementSet

    loop = plant.loop
    rng = np.random.default_rng(0)
    x = loop.x_trim.copy()
    x[loop.system.layout.q2] += rng.normal(size=loop.system.layout.n_elastic)
    values = MeasurementSet(loop.system).evaluate(x, loop.x_trim)
    mine = plant.operator.history(x[None])[0]
    assert np.allclose(mine, [values[n] for n in plant.operator.names], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("n_modes, moment_tol, force_tol", [(80, 5e-3, 0.02), (290, 1e-4, 5e-3)])
def test_station_loads_balance_the_tip_load(models_dir, n_modes, moment_tol, force_tol):
    """Equilibrium of the part outboard of each station, independent of the modal recovery
    x2 = Phi2 q2: the elastica (1 m, EI 1e4 N m^2) under a dead tip force P = 1e4 N (-z),
    nonlinear statics (tip at x = 0.94 m).  M2 at a station is P times the deformed
    x-distance to the tip, |(f1, f3)| is P.  The recovery converges slowly with modes,
    as a point load's does (root M2 5% low on 20 modes, 1.6% on 40, 0.08% on 80)."""
    from flexase.analyses.loads.stations import LoadOperator
    from flexase.dynamics.system import AeroelasticSystem
    from flexase.modal.basis import modal_basis
    from flexase.solvers.statics import model_loads, solve_static
    from flexase.structure import build_structure

    nodes = (0, 10, 25, 40)
    model = with_extra_stations(load_model(models_dir / "elastica.toml"),
                                [{"name": f"s{i}", "beam": "beam", "index": i, "quantities": ["f1", "f3", "M2"]}
                                 for i in nodes])
    structure = build_structure(model)
    modes = modal_basis(structure, n_modes)
    solution = solve_static(structure, modes, model_loads(structure, 1.0))
    assert solution.converged
    system = AeroelasticSystem(structure, modes)
    operator = LoadOperator(system, stations_of(model))
    x = np.zeros(system.layout.size)
    x[system.layout.q2] = solution.q2
    loads = dict(zip(operator.names, operator.history(x[None])[0]))
    positions = solution.shape.positions
    assert positions[-1][0] == pytest.approx(0.94, abs=0.01)
    for i in nodes:
        arm = positions[-1][0] - positions[i][0]
        assert abs(loads[f"s{i}_M2"]) == pytest.approx(1e4 * arm, rel=moment_tol), i
        assert math.hypot(loads[f"s{i}_f1"], loads[f"s{i}_f3"]) == pytest.approx(1e4, rel=force_tol), i


def test_peaks_minima_and_correlated_loads():
    t = np.linspace(0.0, 2.0, 201)
    loads = np.column_stack([np.sin(np.pi * t), np.cos(np.pi * t), t])
    res = case_loads(t, loads, ["a_M1", "a_M2", "b_M2"], ["a", "a", "b"], np.zeros(3))
    assert res.peak[0] == pytest.approx(1.0) and res.t_peak_s[0] == pytest.approx(0.5)
    assert res.minimum[0] == pytest.approx(-1.0) and res.t_min_s[0] == pytest.approx(1.5)
    assert res.correlated("a_M1", "max") == pytest.approx({"a_M1": 1.0, "a_M2": 0.0}, abs=1e-12)
    assert res.correlated("a_M2", "min") == pytest.approx({"a_M1": 0.0, "a_M2": -1.0}, abs=1e-12)
    assert res.extreme("b_M2", "abs") == pytest.approx(2.0)
    row = flat_columns(res)
    assert row["a_M1_max__a_M2"] == pytest.approx(0.0, abs=1e-12) and "a_M1_max__b_M2" not in row


def test_tuned_family_scaling_and_search_against_a_grid():
    fam = TunedGustFamily(u_ref_m_s=2.0, h_ref_m=10.0, h_min_m=2.0, h_max_m=50.0, airspeed_m_s=12.2)
    assert fam.velocity_m_s(10.0 * 64) == pytest.approx(4.0)  # (64)^(1/6) = 2
    gust = fam.gust(10.0)
    assert gust(gust.duration_s / 2) == pytest.approx(2.0)  # an up-gust peaks at +U mid-way
    assert gust(-0.1) == 0.0 and gust(gust.duration_s + 0.1) == 0.0
    down = TunedGustFamily(2.0, 10.0, 2.0, 50.0, 12.2, direction="down").gust(10.0)
    assert down(down.duration_s / 2) == pytest.approx(-2.0)
    with pytest.raises(InputError, match="gradient_length_m"):
        fam.gust(60.0)

    def load(h):  # a tuned response: peak at H = 17 m
        return math.exp(-(math.log(h / 17.0)) ** 2)

    grid = fam.grid(8)
    assert grid[0] == pytest.approx(2.0) and grid[-1] == pytest.approx(50.0)
    found = worst_case_search(load, 2.0, 50.0, sense="max")
    assert found.gradient_length_m == pytest.approx(17.0, rel=0.02)
    assert found.value >= max(load(h) for h in grid)
    assert len(found.evaluations) <= 20


@pytest.mark.parametrize("kwargs, key", [({"u_ref_m_s": -1.0}, "u_ref_m_s"), ({"h_min_m": 60.0}, "h_min_m"),
                                         ({"direction": "sideways"}, "direction")])
def test_bad_family_is_named(kwargs, key):
    base = dict(u_ref_m_s=2.0, h_ref_m=10.0, h_min_m=2.0, h_max_m=50.0, airspeed_m_s=12.2)
    with pytest.raises(InputError, match=key):
        TunedGustFamily(**{**base, **kwargs})


def test_spectral_and_covariance_routes_agree(plant):
    system = linear_load_system(plant)
    freq = spectral_loads(plant, 100.0, system=system)
    a_bar, n0 = covariance_loads(plant, 100.0, system=system)
    big = a_bar > 1e-3 * a_bar.max()
    assert big.sum() >= 10
    assert np.allclose(freq.a_bar[big], a_bar[big], rtol=5e-3)
    assert np.allclose(freq.n0_hz[big], n0[big], rtol=5e-3)


def test_tuned_gust_loads_follow_the_linear_loop_at_small_amplitude(plant):
    """A small 1-cos gust through the nonlinear loop against the linear loop's response."""
    import control

    fam = TunedGustFamily(0.01, 10.0, 5.0, 40.0, plant.airspeed_m_s)
    run = run_case(plant, "H10", fam.gust(10.0), 8.0, 0.02)
    assert run.completed
    a, b, c = linear_load_system(plant)
    w = np.array([fam.gust(10.0)(t) for t in run.t])
    lin = control.forced_response(control.ss(a, b, c, 0), T=run.t, U=w[None]).outputs
    lin = np.atleast_2d(lin).T
    i = plant.operator.names.index("M2_mid")
    dev = run.loads[:, i] - plant.trim_loads[i]
    assert np.abs(dev - lin[:, i]).max() < 0.03 * np.abs(lin[:, i]).max()


def test_cases_in_two_forked_workers_match_one(plant):
    fam = TunedGustFamily(1.0, 10.0, 5.0, 40.0, plant.airspeed_m_s)
    jobs = [(f"H{h:g}", fam.gust(h), 4.0) for h in (5.0, 20.0)]
    serial = run_cases(plant, jobs, 0.05, workers=1)
    forked = run_cases(plant, jobs, 0.05, workers=2)
    for s, f in zip(serial, forked):
        assert s.label == f.label and s.status == f.status == "completed"
        assert np.array_equal(s.loads, f.loads)


# -- the spec and the command -----------------------------------------------------------------
from flexase.analyses.loads.spec import load_spec, spec_from_dict  # noqa: E402
from flexase.errors import SpecError  # noqa: E402


def small_spec(models_dir, controller):
    return {"loads": {"model": str(models_dir / "flying_wing.toml"), "controller": str(controller),
                      "n_modes": MODES, "step_s": 0.05, "t_end_s": 6.0, "workers": 1},
            "station": [dict(e) for e in EXTRA[:1]],
            "tuned": {"U_ref_m_s": 1.0, "H_ref_m": 10.0, "gradient_lengths_m": [5.0, 15.0]},
            "turbulence": {"sigma_m_s": 0.5, "scale_length_m": 100.0, "seeds": [1], "duration_s": 8.0},
            "search": {"load": "s70_M2", "sense": "min", "max_evaluations": 4}}


def test_the_shipped_example_is_valid(models_dir):
    spec = load_spec(models_dir / "loads_example.toml")
    assert spec.n_modes == 150 and spec.workers == 2 and spec.controller is None
    assert len(spec.tuned.gradient_lengths_m) == 8 and len(spec.turbulence.seeds) == 4
    assert spec.search.load in spec.load_names


@pytest.mark.parametrize("change, key", [
    (lambda d: d["turbulence"].update(sigma_m_s=-0.5), "turbulence.sigma_m_s"),
    (lambda d: d["tuned"].update(gradient_lengths_m=[5.0, 40.0]), "tuned.gradient_lengths_m"),
    (lambda d: d["loads"].update(stations=["midspan", "nowhere"]), "loads.stations"),
    (lambda d: d["search"].update(load="tip_M2"), "search.load"),
    (lambda d: d["search"].update(H_max_m=80.0), "search.H_max_m"),
    (lambda d: d["loads"].update(colour="red"), "loads.colour"),
    (lambda d: d["tuned"].update(U_ref=1.0), "tuned.U_ref"),
    (lambda d: d.update(extra={}), "extra"),
    (lambda d: d["turbulence"].update(discard_s=9.0), "turbulence.discard_s"),
    (lambda d: d["station"][0].update(beam="tail"), "station[0].beam"),
])
def test_a_spec_that_cannot_be_simulated_is_refused_with_the_key(models_dir, controller16, tmp_path, change, key):
    data = small_spec(models_dir, controller16)
    change(data)
    with pytest.raises(SpecError) as info:
        spec_from_dict(data, tmp_path / "spec.toml")
    assert info.value.where.startswith(key), str(info.value)


def test_flexase_loads_writes_plots_and_summary(models_dir, controller16, tmp_path, capsys):
    import json

    from flexase.cli.main import main

    data = small_spec(models_dir, controller16)
    lines = []
    for table, body in data.items():
        items = body if isinstance(body, list) else [body]
        for item in items:
            lines.append(f"[[{table}]]" if isinstance(body, list) else f"[{table}]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in item.items()]
    spec = tmp_path / "loads.toml"
    spec.write_text("\n".join(lines) + "\n")
    assert main(["loads", str(spec), "--out", str(tmp_path / "out"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for name in ("loads.json", "cases.csv", "envelope.png", "correlated.png", "tuned_gust.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    assert json.loads((tmp_path / "out" / "loads.json").read_text())["search"] == report["search"]
    s = report["search"]
    searched = {c["gradient_length_m"]: c["loads"]["s70_M2"]["min"] for c in report["cases"] if c["kind"] == "search"}
    assert len(searched) == len(s["evaluations"]) <= 4
    assert s["found"]["value"] == pytest.approx(min(searched.values()))
    assert s["grid_best"]["value"] == pytest.approx(min(report["tuned"]["loads"]["s70_M2"]["min"]))
    crit = report["critical"]["s70_M2"]["min"]
    case = next(c for c in report["cases"] if c["label"] == crit["case"])
    assert case["loads"]["s70_M2"]["min"] == pytest.approx(crit["value"])
    assert set(crit["correlated"]) == {"s70_f3", "s70_M1", "s70_M2", "s70_M3"}
    turb = report["turbulence"]["loads"]["s70_M2"]
    assert turb["a_bar"] == pytest.approx(turb["a_bar_covariance"], rel=5e-3)


def test_flexase_loads_refuses_a_bad_spec_before_running(models_dir, controller16, tmp_path, capsys):
    from flexase.cli.main import main

    spec = tmp_path / "bad.toml"
    spec.write_text(f'[loads]\nmodel = "{models_dir / "flying_wing.toml"}"\ncontroller = "{controller16}"\n'
                    '[turbulence]\nsigma_m_s = -1.0\nscale_length_m = 100.0\nseeds = [1]\nduration_s = 5.0\n')
    assert main(["loads", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert "turbulence.sigma_m_s" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_small_turbulence_rms_follows_the_linear_psd_answer(plant):
    """sigma = 0.05 m/s: the nonlinear r.m.s. root bending moment (8 seeds x 100 s, 16 modes)
    within 10% of sigma A-bar, the statistical error of the estimate below 5%."""
    from flexase.aero.turbulence import VonKarmanTurbulence
    from flexase.analyses.loads.process import turbulence_statistics

    sigma, length = 0.05, 100.0
    jobs = [(f"seed{s}", VonKarmanTurbulence(sigma, length, plant.airspeed_m_s, seed=s, duration_s=100.0,
                                             sample_interval_s=0.01, fade_in_s=2.0).intensity, 100.0)
            for s in range(8)]
    runs = run_cases(plant, jobs, 0.05, workers=2)
    assert all(r.completed for r in runs)
    rms, rel = turbulence_statistics(runs, plant.trim_loads, 5.0)
    i = plant.operator.names.index("M2_mid")
    linear = sigma * spectral_loads(plant, length).a_bar[i]
    assert rel[i] < 0.05
    assert rms[i] == pytest.approx(linear, rel=0.10)
