"""Issue 25 in campaigns: the tuned 1-cos and von Karman gust kinds of ``[[grid.gust]]``,
the station columns of results.csv, turbulence on both routes, the ``[search]`` table and
the Parquet copy of the results."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import campaign_rows, dask_cluster, wait_for_rows
from flexase.analyses.campaign import case_id, load_spec, run_campaign, spec_from_dict
from flexase.analyses.campaign.engine import campaign_identity, load_columns
from flexase.cli import main
from flexase.errors import SpecError

REPO = Path(__file__).resolve().parents[1]


def _data(models_dir, controller, gusts, *, t_end=20.0, **campaign):
    return {"campaign": {"model": str(models_dir / "flying_wing.toml"), "controller": str(controller),
                         "n_modes": 16, "step_s": 0.05, "t_end_s": t_end, **campaign},
            "grid": {"gust": gusts}}


def _toml(data):
    """A spec's tables as TOML (JSON's strings, numbers and arrays are TOML's)."""
    import json

    lines = ["[campaign]", *(f"{k} = {json.dumps(v)}" for k, v in data["campaign"].items()), "[grid]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in data["grid"].items() if k != "gust"]
    for gust in data["grid"]["gust"]:
        lines += ["[[grid.gust]]", *(f"{k} = {json.dumps(v)}" for k, v in gust.items())]
    return "\n".join(lines) + "\n"


TUNED = {"kind": "tuned_one_minus_cosine", "U_ref_m_s": 2.0, "H_ref_m": 30.0, "H_min_m": 3.0, "H_max_m": 60.0,
         "count": 4}
TURBULENCE = {"kind": "von_karman", "sigma_m_s": [0.5, 1.0], "scale_length_m": 100.0, "seeds": [1, 2, 3],
              "duration_s": 10.0}


# --------------------------------------------------------------------------------------
# the spec
# --------------------------------------------------------------------------------------
def test_tuned_and_turbulence_tables_make_their_cases(models_dir, controller16):
    """A tuned family: one case per H, U = U_ref (H/H_ref)^(1/6), up-gusts (u_g < 0, eq. 45's
    sign), log-spaced H with both ends; turbulence: sigma x L x seeds, the record's length
    in t_g_s; ids distinct."""
    spec = spec_from_dict(_data(models_dir, controller16, [TUNED, TURBULENCE]), "test")
    cases = spec.cases()
    tuned = [c for c in cases if c.gust_kind == "tuned_one_minus_cosine"]
    assert [c.gradient_length_m for c in tuned] == pytest.approx(np.geomspace(3.0, 60.0, 4))
    assert [c.u_g_m_s for c in tuned] == pytest.approx([-2.0 * (h / 30.0) ** (1 / 6) for h in
                                                        np.geomspace(3.0, 60.0, 4)])
    assert tuned[0].gust_shape == "uniform" and tuned[0].duration_s == pytest.approx(2 * 3.0 / 12.2)
    turbulence = [c for c in cases if c.gust_kind == "von_karman"]
    assert [(c.sigma_m_s, c.seed) for c in turbulence] == [(s, k) for s in (0.5, 1.0) for k in (1, 2, 3)]
    assert {(c.t_g_s, c.fade_in_s, c.scale_length_m, c.u_g_m_s) for c in turbulence} == {(10.0, 2.0, 100.0, 0.0)}
    identity = campaign_identity(spec, spec.model_path.read_bytes(), controller16.read_bytes())
    ids = [case_id(c, identity) for c in cases]
    assert len(set(ids)) == len(ids) == 4 + 6
    down = spec_from_dict(_data(models_dir, controller16, [{**TUNED, "direction": "down"}]), "test").cases()
    assert [c.u_g_m_s for c in down] == pytest.approx([-c.u_g_m_s for c in tuned])


def test_an_explicit_tuned_grid_and_the_stations_key(models_dir, controller16):
    data = _data(models_dir, controller16, [{"kind": "tuned_one_minus_cosine", "U_ref_m_s": 1.0, "H_ref_m": 10.0,
                                             "gradient_length_m": [10.0, 20.0]}], stations=["midspan"])
    spec = spec_from_dict(data, "test")
    assert [c.u_g_m_s for c in spec.cases()] == pytest.approx([-1.0, -2.0 ** (1 / 6)])
    assert (spec.stations, spec.loads, spec.load_stations) == (("midspan",), ("M2_mid",), ("midspan",))


@pytest.mark.parametrize("gust, campaign, key, reason", [
    ({**TURBULENCE, "sigma_m_s": [1.0, -0.5]}, {}, "grid.gust[0].sigma_m_s[1]", "positive"),
    ({**TURBULENCE, "sigma_m_s": 0.0}, {}, "grid.gust[0].sigma_m_s", "positive"),
    ({**TURBULENCE, "duration_s": 17.0}, {}, "grid.gust[0].duration_s", "must come after it"),
    ({**TURBULENCE, "seeds": [1, 1]}, {}, "grid.gust[0].seeds", "distinct"),
    ({**TURBULENCE, "seeds": [1.5]}, {}, "grid.gust[0].seeds[0]", "integer"),
    ({**TURBULENCE, "fade_in_s": 11.0}, {}, "grid.gust[0].fade_in_s", "longer than the record"),
    ({**TURBULENCE, "u_g_m_s": 1.0}, {}, "grid.gust[0].u_g_m_s", "not a key of a 'von_karman' gust"),
    ({**TURBULENCE, "seed": 1}, {}, "grid.gust[0].seed", "unknown key"),
    ({k: v for k, v in TURBULENCE.items() if k != "seeds"}, {}, "grid.gust[0].seeds", "missing"),
    ({**TUNED, "H_max_m": 100.0}, {}, "grid.gust[0].H_max_m", "must come after it"),
    ({**TUNED, "gradient_length_m": [5.0]}, {}, "grid.gust[0].H_min_m", "not both"),
    ({k: v for k, v in TUNED.items() if k != "count"}, {}, "grid.gust[0].count", "missing"),
    ({**TUNED, "H_ref_m": -30.0}, {}, "grid.gust[0].H_ref_m", "positive"),
    ({**TUNED, "direction": "sideways"}, {}, "grid.gust[0].direction", "must be one of"),
    ({**TUNED, "t_g_s": 1.0}, {}, "grid.gust[0].t_g_s", "not a key of a 'tuned_one_minus_cosine' gust"),
    (TUNED, {"stations": ["tip"]}, "campaign.stations", "not load stations"),
    (TUNED, {"stations": "midspan"}, "campaign.stations", "array of station names"),
])
def test_a_spec_that_cannot_be_simulated_is_refused_naming_the_key(models_dir, controller16, tmp_path, capsys,
                                                                    gust, campaign, key, reason):
    """Refused on the spec, before any case (no folder made), one line, exit 2."""
    shutil.copyfile(models_dir / "flying_wing.toml", tmp_path / "flying_wing.toml")
    data = _data(tmp_path, controller16, [gust], **campaign)
    data["campaign"]["model"] = "flying_wing.toml"
    path = tmp_path / "spec.toml"
    path.write_text(_toml(data))
    with pytest.raises(SpecError) as err:
        load_spec(path)
    assert err.value.where == key and reason in err.value.reason, err.value
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    message = capsys.readouterr().err
    assert message.count("\n") == 1 and f"{path}: {key}: " in message
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------
# station columns
# --------------------------------------------------------------------------------------
STATION_MEASUREMENTS = "".join(
    f'\n[[measurement]]\nname = "{q}_{s}"\nnode_set = "{n}"\nquantity = "{q}"\n'
    for q, s, n in (("M1", "mid", "midspan"), ("f3", "y12", "y12"), ("M1", "y12", "y12"), ("M2", "y12", "y12")))


@pytest.fixture(scope="module")
def station_model(models_dir, tmp_path_factory):
    """The flying wing with load stations ``midspan`` (M2_mid, M1_mid) and ``y12`` (12 m
    outboard: f3, M1, M2)."""
    text = (models_dir / "flying_wing.toml").read_text()
    text = text.replace('tip = [{ beam = "wing", index = -1 }]',
                        'y12 = [{ beam = "wing", index = 80 }]\ntip = [{ beam = "wing", index = -1 }]')
    path = tmp_path_factory.mktemp("stations") / "flying_wing.toml"
    path.write_text(text + STATION_MEASUREMENTS)
    return path


def _settings(model, controller, stations, *, t_end, step=0.05, route="in-process", **kwargs):
    from flexase.analyses.campaign.case_data import CaseSettings

    return CaseSettings(model.read_bytes(), model.name, controller.read_bytes(), 16, step, t_end, route=route,
                        stations=tuple(stations), **kwargs)


def test_a_case_records_each_station_load_s_extremes_and_correlated_loads(station_model, controller16):
    """A tuned up-gust and a turbulence case on the in-process route: per load its largest
    and smallest value with their times, its trim value and the station's other loads at
    those instants.  Checked against the bending moment's own path (the M2_mid measurement,
    :class:`MeasurementSet`, gives peak_M2_change_N_m): the station column's extreme less the
    trim is that signed peak."""
    from flexase.analyses.campaign import run_case
    from flexase.analyses.loads.monitor import column_names

    spec = spec_from_dict(_data(station_model.parent, controller16, [
        {**TUNED, "H_min_m": 10.0, "H_max_m": 10.0, "count": 1},
        {**TURBULENCE, "sigma_m_s": 1.0, "seeds": 4, "duration_s": 4.0}], t_end=6.0), station_model.parent / "x")
    assert spec.stations == ("midspan", "y12")
    assert spec.loads == ("M2_mid", "M1_mid", "f3_y12", "M1_y12", "M2_y12")
    settings = _settings(station_model, controller16, spec.stations, t_end=6.0)
    for case in spec.cases():
        result = run_case(case, settings)
        assert result.status == "completed", result.message
        loads = result.loads
        assert list(loads) == column_names(spec.loads, spec.load_stations)
        assert "M2_mid_max__M1_mid" in loads and "M2_y12_min__f3_y12" in loads and "M2_mid_max__M2_y12" not in loads
        up, down = loads["M2_mid_max"] - loads["M2_mid_trim"], loads["M2_mid_min"] - loads["M2_mid_trim"]
        signed = up if abs(up) >= abs(down) else down
        assert signed == pytest.approx(result.peak_M2_change_N_m, rel=1e-9, abs=1e-6)
        for name in spec.loads:
            assert loads[f"{name}_min"] <= loads[f"{name}_trim"] <= loads[f"{name}_max"]
            assert 0.0 <= loads[f"{name}_t_min_s"] <= 6.0 and 0.0 <= loads[f"{name}_t_max_s"] <= 6.0
        for which in ("max", "min"):
            assert loads["M1_y12_min"] <= loads[f"M2_y12_{which}__M1_y12"] <= loads["M1_y12_max"]
        # an up-gust bends the wing up: M2 < 0 carries the lift, so the largest bending is the minimum
        assert loads["M2_mid_min"] < loads["M2_mid_trim"] < 0.0


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """``dask scheduler`` and ``dask worker`` (2 single-threaded worker processes) on 127.0.0.1."""
    import os

    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0"}
    yield from dask_cluster(tmp_path_factory.mktemp("dask"), env)


def test_a_killed_campaign_of_the_new_kinds_resumes_one_row_per_case(station_model, controller16, scheduler,
                                                                      tmp_path):
    """``flexase campaign --scheduler`` of tuned gusts and turbulence, SIGKILLed after its
    first row; a wide row cut short by the kill is moved aside on the rerun, which runs
    only the missing cases: one row per case id, each with its station columns."""
    import os
    import signal
    import subprocess
    import sys

    from conftest import default_signals
    from flexase.analyses.campaign.engine import load_columns
    from flexase.analyses.campaign.results import COLUMNS

    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(_toml(_data(station_model.parent, controller16, [
        {**TUNED, "H_min_m": 3.0, "H_max_m": 30.0, "count": 3},
        {**TURBULENCE, "sigma_m_s": 1.0, "seeds": [1, 2], "duration_s": 8.0}], t_end=12.0)))
    spec = load_spec(spec_path)
    out = tmp_path / "out"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}

    def campaign():
        return subprocess.Popen([sys.executable, "-m", "flexase.cli", "campaign", str(spec_path), "--scheduler",
                                 scheduler, "--out", str(out), "--json"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env, cwd=REPO, preexec_fn=default_signals)

    first = campaign()
    wait_for_rows(out / "results.csv", first, 1)
    first.send_signal(signal.SIGKILL)
    first.communicate(timeout=60)
    kept = campaign_rows(out / "results.csv")
    assert 1 <= len(kept) < 5
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header == [*COLUMNS, *load_columns(spec)] and "M2_y12_max__M1_y12" in header
    with open(out / "results.csv", "a") as fh:  # a wide row cut short by the kill
        fh.write(",".join(kept[0][c] for c in header[:len(COLUMNS) + 7]))
    second = campaign()
    stdout, stderr = second.communicate(timeout=900)
    assert second.returncode == 0, stderr[-2000:]
    assert "damaged row" in stderr and (out / "results.csv.damaged-1").is_file()
    rows = campaign_rows(out / "results.csv")
    assert len(rows) == 5 and len({r["case_id"] for r in rows}) == 5
    assert {r["case_id"] for r in rows} >= {r["case_id"] for r in kept}
    assert all(r["status"] == "completed" and float(r["M2_y12_min"]) < float(r["M2_y12_trim"]) for r in rows)
    assert sorted(r["gust_kind"] for r in rows) == ["tuned_one_minus_cosine"] * 3 + ["von_karman"] * 2


# --------------------------------------------------------------------------------------
# turbulence on both routes
# --------------------------------------------------------------------------------------
def test_the_plant_builds_the_same_turbulence_record_as_the_in_process_route(station_model):
    """The FMU route hands the case's gust to the plant FMU as parameters
    (:meth:`Gust.fmu_parameters`); the plant FMU reads them back
    (:func:`flexase.params.gust_from_parameters`) and the plant builds the record: its gust
    intensity at every time is the in-process route's, bit for bit, per seed."""
    from flexase.analyses.campaign.case_data import CaseParameters
    from flexase.params import gust_from_parameters
    from flexase.runtime.plant import AircraftPlant

    t = np.linspace(-0.5, 9.0, 1901)
    records = []
    for seed in (1, 2):
        case = CaseParameters(227.0, 12.2, "von_karman", "uniform", 0.0, t_g_s=8.0, sigma_m_s=1.0,
                              scale_length_m=100.0, seed=seed, fade_in_s=2.0)
        parameters = case.gust.fmu_parameters()
        plant = AircraftPlant(station_model, n_modes=16, gust=gust_from_parameters(parameters), max_step_s=0.02)
        fmu_record = np.array([plant.gust_intensity(x) for x in t])
        in_process = np.array([float(case.gust_function(0.02)(x)) for x in t])
        assert np.array_equal(fmu_record, in_process)
        assert np.ptp(in_process) > 0.3 and np.all(in_process[(t > 8.0) | (t < 0.0)] == 0.0)
        records.append(in_process)
    assert np.max(np.abs(records[0] - records[1])) > 0.3  # another seed, another record


def test_turbulence_gives_the_same_loads_on_the_fmu_and_in_process_routes(station_model, controller16, scheduler,
                                                                           tmp_path):
    """A closed-loop turbulence case (sigma = 1 m/s, 4 s record) through the built FMUs
    (fmpy) and in process: the station loads' increments from the trim agree within 2%
    (the DARPA comparison of test_campaign allows 8% for the commands held over the step;
    measured here 5e-4), and another seed's differ by more than ten times that, so the
    FMU ran this seed's record."""
    from distributed import Client

    def data(seed, **campaign):
        return _data(station_model.parent, controller16, [{**TURBULENCE, "sigma_m_s": 1.0, "seeds": [seed],
                                                           "duration_s": 4.0}], t_end=6.0, step_s=0.02, **campaign)

    with Client(scheduler, timeout="60s") as client:
        runs = {}
        for name, seed, route in (("a", 1, "in-process"), ("b", 1, "fmu"), ("c", 2, "in-process")):
            spec = spec_from_dict(data(seed, route=route), tmp_path / name)
            (runs[name],) = run_campaign(spec, tmp_path / name, client=client, plots=False).rows
    a, b, c = runs["a"], runs["b"], runs["c"]
    assert a["status"] == b["status"] == c["status"] == "completed", (a["message"], b["message"])
    assert (tmp_path / "b" / "fmu" / "FlexibleAircraft.fmu").is_file()
    routes, seeds = [], []
    for load in ("M2_mid", "M2_y12", "M1_y12"):
        assert b[f"{load}_trim"] == pytest.approx(a[f"{load}_trim"], rel=1e-3), load
        for which in ("max", "min"):
            mine, theirs, other = (r[f"{load}_{which}"] - r[f"{load}_trim"] for r in (a, b, c))
            assert theirs == pytest.approx(mine, rel=0.02), (load, which)  # measured: 5e-4 at most
            routes.append(abs(theirs / mine - 1.0))
            seeds.append(abs(other / mine - 1.0))
    assert min(seeds) > 10.0 * max(routes)  # measured: 0.08-0.94 against 5e-4
    assert b["peak_M2_change_N_m"] == pytest.approx(a["peak_M2_change_N_m"], rel=0.08)


# --------------------------------------------------------------------------------------
# the worst-case search
# --------------------------------------------------------------------------------------
def test_the_search_runs_on_the_engine_and_is_set_beside_the_grid(station_model, controller16, scheduler, tmp_path):
    """``[search]``: Brent's bounded search over H of the tuned family, each evaluation a
    case on the cluster recorded with role ``search``; the summary's optimum is the best of
    its evaluations' rows and its grid best the best grid row of the family (both read
    back from results.csv here); a rerun replays the search from the rows and runs nothing."""
    import csv

    from distributed import Client

    data = _data(station_model.parent, controller16, [{**TUNED, "H_min_m": 3.0, "H_max_m": 30.0, "count": 4}],
                 t_end=10.0)
    data["search"] = {"load": "M2_y12", "sense": "min", "max_evaluations": 6}
    spec = spec_from_dict(data, tmp_path / "spec.toml")
    with Client(scheduler, timeout="60s") as client:
        report = run_campaign(spec, tmp_path / "out", client=client, plots=False)
        with open(tmp_path / "out" / "results.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        seen = []
        again = run_campaign(spec, tmp_path / "out", client=client, plots=False,
                             on_case=lambda row, skipped: seen.append(skipped))
    grid = [r for r in rows if r["role"] == "grid"]
    search = [r for r in rows if r["role"] == "search"]
    assert len(grid) == 4 and 3 <= len(search) <= 6 and all(r["status"] == "completed" for r in rows)
    (result,) = report.search
    assert [e[0] for e in result["evaluations"]] == pytest.approx([float(r["gradient_length_m"]) for r in search])
    assert [e[1] for e in result["evaluations"]] == [float(r["M2_y12_min"]) for r in search]
    best = min(search, key=lambda r: float(r["M2_y12_min"]))
    assert result["found"] == {"gradient_length_m": float(best["gradient_length_m"]),
                               "value": float(best["M2_y12_min"])}
    best_grid = min(grid, key=lambda r: float(r["M2_y12_min"]))
    assert result["grid_best"] == {"gradient_length_m": float(best_grid["gradient_length_m"]),
                                   "value": float(best_grid["M2_y12_min"])}
    assert result["search_beats_grid"] == (result["found"]["value"] <= result["grid_best"]["value"])
    assert 3.0 <= result["found"]["gradient_length_m"] <= 30.0
    for r in search:  # the family's U(H) at the searched H
        assert float(r["u_g_m_s"]) == pytest.approx(-2.0 * (float(r["gradient_length_m"]) / 30.0) ** (1 / 6))
    assert again.search == report.search and seen == [True] * 4 and again.skipped == 4
    assert report.to_dict()["search"] == report.search
    # results.parquet (pyarrow, the test extra): the CSV's rows, typed, rewritten on the rerun
    from flexase.analyses.campaign.parquet import read_parquet
    from flexase.analyses.campaign.results import ResultsFile

    assert "results.parquet" in report.files and "results.parquet" in again.files
    table = read_parquet(tmp_path / "out" / "results.parquet")
    recorded = ResultsFile(tmp_path / "out" / "results.csv", load_columns(spec))
    assert [list(r) for r in table] == [recorded.columns] * len(rows) and len(table) == len(recorded.rows)
    for got in table:
        want = recorded.rows[got["case_id"]]
        for column in recorded.columns:
            if column in recorded.numeric:
                assert isinstance(got[column], float) and (got[column] == want[column] or
                                                           (np.isnan(got[column]) and np.isnan(want[column]))), column
            else:
                assert got[column] == want[column], column
    assert {r["role"] for r in table} == {"grid", "search"} and any(np.isnan(r["t_g_s"]) for r in table)


@pytest.mark.parametrize("search, gusts, key, reason", [
    ({"load": "M3_tip"}, [TUNED], "search.load", "not a monitored load"),
    ({"load": "M2_mid", "H_max_m": 200.0}, [TUNED], "search.H_max_m", "must come after it"),
    ({"load": "M2_mid", "H_min_m": 10.0, "H_max_m": 10.0}, [TUNED], "search.H_max_m", "must be >"),
    ({"load": "M2_mid"}, [TURBULENCE], "search", "tuned_one_minus_cosine"),
    ({"load": "M2_mid", "gust": 0}, [TURBULENCE, TUNED], "search.gust", "not a tuned_one_minus_cosine table"),
    ({"load": "M2_mid", "max_evaluations": 2}, [TUNED], "search.max_evaluations", ">= 3"),
    ({"load": "M2_mid", "sense": "abs"}, [TUNED], "search.sense", "must be one of"),
    ({"load": "M2_mid", "H": 3}, [TUNED], "search.H", "unknown key"),
])
def test_a_search_that_cannot_run_is_refused_naming_the_key(models_dir, controller16, search, gusts, key, reason):
    data = {**_data(models_dir, controller16, gusts), "search": search}
    with pytest.raises(SpecError) as err:
        spec_from_dict(data, "test")
    assert err.value.where == key and reason in err.value.reason, err.value


def test_a_results_parquet_from_elsewhere_is_refused_in_a_fresh_folder(models_dir, controller16, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.parquet").write_bytes(b"someone else's table")
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(_toml(_data(models_dir, controller16, [TUNED])))
    assert main(["campaign", str(spec_path), "--out", str(out)]) == 2
    assert "results.parquet: exists in a folder without a campaign" in capsys.readouterr().err
    assert (out / "results.parquet").read_bytes() == b"someone else's table"


def test_the_shipped_loads_campaign_example_reads():
    """models/loads_campaign_example.toml: 8 tuned gusts and 4 turbulence seeds at 227 kg on
    150 modes, closed loop, a 16-run search for the smallest root M2."""
    spec = load_spec(REPO / "models" / "loads_campaign_example.toml")
    cases = spec.cases()
    assert [c.gust_kind for c in cases] == ["tuned_one_minus_cosine"] * 8 + ["von_karman"] * 4
    assert (spec.n_modes, spec.payloads_kg, spec.controller_path, spec.loads) == (150, (227.0,), None, ("M2_mid",))
    assert (spec.search.load, spec.search.sense, spec.search.max_evaluations) == ("M2_mid", "min", 16)


def test_the_campaign_and_flexase_loads_agree_on_the_tuned_family_and_its_search(models_dir, controller16,
                                                                                 scheduler, tmp_path):
    """Two implementations of the tuned family and its search -- the campaign engine (cases
    on the cluster, U(H) from gust_tables, loads through results.csv) and the loads process
    (analyses/loads: its own family, runner and search loop) -- on the same gusts: the same
    root bending minimum at each H, the same search evaluations and optimum."""
    from distributed import Client

    from flexase.analyses.loads import process, spec as loads_spec

    data = _data(models_dir, controller16, [{"kind": "tuned_one_minus_cosine", "U_ref_m_s": 1.0, "H_ref_m": 10.0,
                                             "gradient_length_m": [5.0, 15.0]}], t_end=6.0)
    data["search"] = {"load": "M2_mid", "sense": "min", "max_evaluations": 4}
    with Client(scheduler, timeout="60s") as client:
        campaign = run_campaign(spec_from_dict(data, tmp_path / "c"), tmp_path / "c", client=client, plots=False)
    loads = process.run_loads(loads_spec.spec_from_dict(
        {"loads": {"model": str(models_dir / "flying_wing.toml"), "controller": str(controller16), "n_modes": 16,
                   "step_s": 0.05, "t_end_s": 6.0, "workers": 1, "stations": ["midspan"]},
         "tuned": {"U_ref_m_s": 1.0, "H_ref_m": 10.0, "gradient_lengths_m": [5.0, 15.0], "gust_start_s": 0.0},
         "search": {"load": "M2_mid", "sense": "min", "max_evaluations": 4}}, tmp_path / "loads.toml"))
    grid = {r["gradient_length_m"]: r["M2_mid_min"] for r in campaign.rows if r["role"] == "grid"}
    theirs = dict(zip(loads.tuned["gradient_lengths_m"], loads.tuned["loads"]["M2_mid"]["min"]))
    assert sorted(grid) == sorted(theirs) == [5.0, 15.0]
    for h in grid:
        assert grid[h] == pytest.approx(theirs[h], rel=1e-9)
    (mine,) = campaign.search
    np.testing.assert_allclose(mine["evaluations"], loads.search["evaluations"], rtol=1e-9)
    assert mine["found"]["value"] == pytest.approx(loads.search["found"]["value"], rel=1e-9)
    assert mine["grid_best"]["gradient_length_m"] == loads.search["grid_best"]["gradient_length_m"]
