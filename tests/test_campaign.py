"""Gust-load campaigns on Dask (``flexase campaign``): the spec file, a 2-worker LocalCluster
campaign, SIGINT and resume, killed workers, a run on a scheduler and workers started here
(127.0.0.1), and the FMU route against the in-process route."""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import campaign_rows, dask_cluster, default_signals, wait_for_rows
from flexase.analyses.campaign import load_spec, run_campaign, spec_from_dict
from flexase.analyses.campaign.results import COLUMNS
from flexase.cli import main
from flexase.errors import SpecError

REPO = Path(__file__).resolve().parents[1]
SUMMARY_KEYS = {"cases", "completed", "diverged", "errors", "skipped", "files", "search"}


def _spec(models_dir, controller, *, u_g=(1.0,), t_g=(1.0,), t_end=3.0, **campaign):
    return {"campaign": {"model": str(models_dir / "flying_wing.toml"), "controller": str(controller),
                         "n_modes": 16, "step_s": 0.05, "t_end_s": t_end, **campaign},
            "grid": {"gust": [{"kind": "darpa", "u_g_m_s": list(u_g), "t_g_s": list(t_g)}]}}


def _write(path, text):
    path.write_text(text)
    return path


# --------------------------------------------------------------------------------------
# the spec file
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("body, key, reason", [
    ("[campaign]\nmodel='flying_wing.toml'\ncontroller='design'\nt_end_s=5\n[grid]\n"
     "[[grid.gust]]\nkind='darpa'\nu_g_m_s=[1]\nt_g_s=[1]\nspeed=3\n", "grid.gust[0].speed", "unknown key"),
    ("[campaign]\nmodel='flying_wing.toml'\ncontroller='design'\nt_end_s=5\n[grid]\n"
     "[[grid.gust]]\nkind='darpa'\nu_g_m_s=[1]\ngradient_length_m=[3]\n", "grid.gust[0].gradient_length_m",
     "not a key of a 'darpa' gust"),
    ("[campaign]\nmodel='flying_wing.toml'\ncontroller='design'\nt_end_s=5\n[grid]\npayload_kg=[300]\n"
     "[[grid.gust]]\nkind='darpa'\nu_g_m_s=[1]\nt_g_s=[1]\n", "grid.payload_kg", "above the model's max_mass_kg"),
    ("[campaign]\nmodel='flying_wing.toml'\ncontroller='design'\nt_end_s=5\n[grid]\n"
     "[[grid.gust]]\nkind='one_minus_cosine'\nu_g_m_s=[1]\ngradient_length_m=[30]\n",
     "grid.gust[0].gradient_length_m", "must come after it"),
    ("[campaign]\nmodel='goland.toml'\ncontroller='design'\nt_end_s=5\n[grid]\n"
     "[[grid.gust]]\nkind='darpa'\nu_g_m_s=[1]\nt_g_s=[1]\n", "campaign.model", "free-flying"),
    ("[campaign]\nmodel='flying_wing.toml'\ncontroller='none.npz'\nt_end_s=5\n[grid]\n"
     "[[grid.gust]]\nkind='darpa'\nu_g_m_s=[1]\nt_g_s=[1]\n", "campaign.controller", "no such file"),
    ("[campaign]\nmodel='flying_wing.toml'\ncontroller='design'\nt_end_s=5\nroute='fmu'\nstep_s=0.03\n[grid]\n"
     "[[grid.gust]]\nkind='darpa'\nu_g_m_s=[1]\nt_g_s=[1]\n", "campaign.t_end_s", "multiple of step_s"),
])
def test_a_bad_spec_names_file_key_and_reason(models_dir, tmp_path, capsys, body, key, reason):
    for name in ("flying_wing.toml", "goland.toml"):  # relative names are relative to the spec file
        shutil.copyfile(models_dir / name, tmp_path / name)
    spec = _write(tmp_path / "spec.toml", body)
    with pytest.raises(SpecError) as err:
        load_spec(spec)
    assert (err.value.where, err.value.path) == (key, str(spec)) and reason in err.value.reason
    assert main(["campaign", str(spec), "--out", str(tmp_path / "out")]) == 2
    message = capsys.readouterr().err
    assert message.count("\n") == 1 and f"{spec}: {key}: " in message and "Traceback" not in message
    assert not (tmp_path / "out").exists()


def test_the_grid_and_its_case_ids(models_dir, controller16):
    """payload x airspeed x each gust table's own product; a 1-cos gust of gradient length
    H at V lasts 2 H / V; ids are stable, distinct, and follow every setting."""
    data = _spec(models_dir, controller16, u_g=(1.0, 2.0), t_g=(1.0,), t_end=5.0)
    data["grid"].update(payload_kg=[0.0, 227.0], airspeed_m_s=[12.2])
    data["grid"]["gust"].append({"kind": "one_minus_cosine", "u_g_m_s": [1.0], "gradient_length_m": [6.1, 12.2],
                                 "shape": "uniform"})
    spec = spec_from_dict(data, "test")
    cases = spec.cases()
    assert len(cases) == 2 * (2 + 2)
    assert [c.duration_s for c in cases if c.gust_kind == "one_minus_cosine"][:2] == pytest.approx([1.0, 2.0])
    assert [c.gust_length_m for c in cases][:4] == pytest.approx([12.2, 12.2, 12.2, 24.4])
    from flexase.analyses.campaign import case_id
    from flexase.analyses.campaign.engine import campaign_identity

    model = spec.model_path.read_bytes()
    ids = [case_id(c, campaign_identity(spec, model, controller16.read_bytes())) for c in cases]
    assert len(set(ids)) == len(ids) and ids == [case_id(c, campaign_identity(spec, model, controller16.read_bytes()))
                                                 for c in spec_from_dict(data, "test").cases()]
    longer = spec_from_dict({**data, "campaign": {**data["campaign"], "t_end_s": 6.0}}, "test")
    assert case_id(cases[0], campaign_identity(longer, model, controller16.read_bytes())) != ids[0]



def test_a_limits_table_limits_the_flaps_of_every_case(models_dir, controller16):
    """``[limits]`` puts the same deflection and rate limits on every control group of the
    model (the ``actuator_limits`` option), changes the case ids, and acts in the
    in-process loop: with a 1.5 deg deflection limit (the trim needs 1.2) the same gust bends the wing more."""
    from flexase.analyses.campaign import case_id, run_case
    from flexase.analyses.campaign.case_data import CaseSettings
    from flexase.analyses.campaign.engine import campaign_identity
    from flexase.model import load_model

    data = _spec(models_dir, controller16, u_g=(2.0,), t_end=2.0)
    plain = spec_from_dict(data, "test")
    limited = spec_from_dict({**data, "limits": {"deflection_deg": 1.5, "rate_deg_s": 20.0}}, "test")
    groups = [f"{g.name}_deg" for g in load_model(models_dir / "flying_wing.toml").control_groups]
    assert plain.options == {}
    assert limited.options["actuator_limits"] == {"deflection_deg": {g: 1.5 for g in groups},
                                                  "rate_deg_s": {g: 20.0 for g in groups}, "thrust_N": {},
                                                  "bandwidth_rad_s": 50.0}
    model, controller = plain.model_path.read_bytes(), controller16.read_bytes()
    (case,) = plain.cases()
    assert case_id(case, campaign_identity(plain, model, controller)) != \
        case_id(case, campaign_identity(limited, model, controller))
    rows = [run_case(case, CaseSettings(model, "flying_wing.toml", controller, 16, 0.05, 2.0, options=s.options))
            for s in (plain, limited)]
    assert [r.status for r in rows] == ["completed", "completed"]
    assert abs(rows[1].peak_M2_change_N_m) > 1.02 * abs(rows[0].peak_M2_change_N_m)  # 4% here

def test_a_limits_spec_runs_end_to_end_on_both_routes(models_dir, controller16, scheduler, tmp_path):
    """Issue 20: a spec with a ``[limits]`` table made every case an ``error`` row
    (``TypeError: '>' not supported between 'float' and 'dict'``: the actuator limits
    overwrote the attitude limit), on both routes, with exit 0."""
    from distributed import Client

    data = _spec(models_dir, controller16, u_g=(1.0,), t_g=(0.5,), t_end=1.0, step_s=0.05)
    data["limits"] = {"deflection_deg": 10.0, "rate_deg_s": 40.0}
    spec = spec_from_dict(data, tmp_path / "a")
    assert spec.attitude_limit_deg == 45.0 and "actuator_limits" in spec.options
    with Client(scheduler, timeout="60s") as client:
        for route in ("in-process", "fmu"):
            routed = spec_from_dict({**data, "campaign": {**data["campaign"], "route": route}}, tmp_path / route)
            (row,) = run_campaign(routed, tmp_path / route, client=client, plots=False).rows
            assert row["status"] == "completed", (route, row["message"])


# --------------------------------------------------------------------------------------
# the example campaign on a 2-worker LocalCluster
# --------------------------------------------------------------------------------------
def test_example_campaign_on_two_workers(models_dir, tmp_path, capsys):
    """models/campaign_example.toml: the controller designed by a worker, 4 cases of 5 s on
    a 2-worker LocalCluster, one row each, the summary, the plots."""
    out = tmp_path / "example"
    assert main(["campaign", str(models_dir / "campaign_example.toml"), "--workers", "2", "--out", str(out),
                 "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert set(summary) == SUMMARY_KEYS
    assert (summary["cases"], summary["completed"], summary["errors"], summary["skipped"]) == (4, 4, 0, 0)
    assert summary["files"] == ["results.csv", "results.parquet", "controller.npz", "loads_envelope.png",
                                "gust_map.png"]
    for name in summary["files"]:
        assert (out / name).stat().st_size > 0
    assert "4/4 cases" in captured.err and "ETA" in captured.err
    rows = campaign_rows(out / "results.csv")
    assert list(rows[0]) == [*COLUMNS, "M2_mid_max", "M2_mid_t_max_s", "M2_mid_min", "M2_mid_t_min_s", "M2_mid_trim"]
    assert len({r["case_id"] for r in rows}) == 4
    assert {(float(r["u_g_m_s"]), float(r["t_g_s"])) for r in rows} == {(1.0, 1.0), (2.0, 1.0), (1.0, 2.0), (2.0, 2.0)}
    for r in rows:
        assert r["status"] == "completed" and r["outcome"] in ("returned", "undecided") and r["t_end_s"] == "5.0"
        assert float(r["peak_attitude_change_deg"]) > 0 and float(r["wall_s"]) > float(r["setup_s"]) >= 0
    # gusts this small load the wing linearly: twice the strength, twice the root moment
    moment = {(float(r["u_g_m_s"]), float(r["t_g_s"])): float(r["peak_M2_change_N_m"]) for r in rows}
    for t_g in (1.0, 2.0):
        assert moment[2.0, t_g] / moment[1.0, t_g] == pytest.approx(2.0, rel=0.05)
    # each worker set up the plant once: at most one case per worker paid for it
    assert sum(float(r["setup_s"]) > 0 for r in rows) <= len({r["worker"] for r in rows})
    again = run_campaign(load_spec(models_dir / "campaign_example.toml"), out)
    assert (again.skipped, again.completed) == (4, 4)  # everything recorded: no cluster started


# --------------------------------------------------------------------------------------
# a scheduler and two workers started here
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """``dask scheduler`` and ``dask worker`` (2 single-threaded worker processes under
    their nannies) on 127.0.0.1; a case survives one worker death (allowed-failures 1)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1",
           "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0"}
    yield from dask_cluster(tmp_path_factory.mktemp("dask"), env)


def _cli(*args):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    return subprocess.Popen([sys.executable, "-m", "flexase.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=REPO, preexec_fn=default_signals)


def test_sigint_keeps_finished_rows_and_a_rerun_on_the_scheduler_resumes(models_dir, controller16, scheduler,
                                                                         tmp_path):
    """``flexase campaign --scheduler``: SIGINT after the first row exits 130 without a
    traceback and keeps the finished rows; a row cut short is ignored; the rerun into the
    same folder runs only the rest and reports them skipped."""
    # six cases of 4000 steps (1-3 s each) on two workers: the Ctrl-C lands two case lengths
    # before the last row could be written.  With four cases of 240 steps (0.1 s) all four
    # rows were sometimes written before the CLI had seen the signal.
    spec = tmp_path / "spec.toml"
    spec.write_text(f"[campaign]\nmodel = '{models_dir / 'flying_wing.toml'}'\ncontroller = '{controller16}'\n"
                    "n_modes = 16\nstep_s = 0.01\nt_end_s = 40.0\n[grid]\n[[grid.gust]]\nkind = 'darpa'\n"
                    "u_g_m_s = [0.5, 0.75, 1.0, 1.25, 1.5, 2.0]\nt_g_s = [1.0]\n")
    out = tmp_path / "out"
    run = _cli("campaign", str(spec), "--scheduler", scheduler, "--out", str(out), "--json")
    wait_for_rows(out / "results.csv", run, 1)
    run.send_signal(signal.SIGINT)
    stdout, stderr = run.communicate(timeout=120)
    assert run.returncode == 130, stderr[-2000:]
    assert "Traceback" not in stderr
    kept = campaign_rows(out / "results.csv")
    assert 1 <= len(kept) < 6 and all(r["status"] == "completed" for r in kept)
    with open(out / "results.csv", "a") as fh:
        fh.write(kept[0]["case_id"][:8] + ",227.0,12")  # a row cut short by a killed process
    rerun = _cli("campaign", str(spec), "--scheduler", scheduler, "--out", str(out), "--json")
    stdout, stderr = rerun.communicate(timeout=600)
    assert rerun.returncode == 0, stderr[-2000:]
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert (summary["cases"], summary["skipped"], summary["completed"]) == (6, len(kept), 6)
    rows = campaign_rows(out / "results.csv")
    assert len(rows) == 6 and {r["case_id"] for r in rows} >= {r["case_id"] for r in kept}
    assert sorted(float(r["u_g_m_s"]) for r in rows) == [0.5, 0.75, 1.0, 1.25, 1.5, 2.0]
    # small gusts: the root moment is linear in u_g to first order
    peaks = {float(r["u_g_m_s"]): float(r["peak_M2_change_N_m"]) for r in rows}
    assert peaks[1.0] / peaks[0.5] == pytest.approx(2.0, rel=0.02)


def _kill_the_worker_running(watcher, chosen, timeout=300.0):
    """Wait for a worker running exactly one case, the first whose key ``chosen(key)``
    accepts; SIGKILL that worker process by its PID and wait until the scheduler has seen it
    go.  Returns (key, pid)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for address, keys in watcher.processing().items():
            cases = [str(k) for k in keys if str(k).startswith("case-")]
            if len(cases) == 1 and chosen(cases[0]):
                pid = watcher.run(os.getpid, workers=[address], on_error="ignore").get(address)
                if pid is None:
                    continue
                os.kill(pid, signal.SIGKILL)
                while address in watcher.scheduler_info()["workers"] and time.monotonic() < deadline:
                    time.sleep(0.1)
                return cases[0], pid
        time.sleep(0.1)
    raise AssertionError("no worker ran a case alone in time")


def test_a_killed_worker_case_is_retried_then_recorded_as_error(models_dir, controller16, scheduler, tmp_path):
    """SIGKILL (by PID) the worker running case A, then the one running its retry: A is
    recorded as error with the reason; kill the worker running another case B once: B is
    retried on another worker and completes; nothing hangs or is lost."""
    from distributed import Client

    # cases of 2000 steps (about 3 s of work each): a retry is still running when the watcher,
    # back from waiting for the killed worker to go, sees it.  With 60-step cases (0.8 s) the
    # SIGKILL sometimes landed after the case had finished; its result then died with the
    # worker, dask recomputed it as a lost result, not a failure, and the case completed.
    spec = spec_from_dict(_spec(models_dir, controller16, u_g=(0.5, 1.0, 1.5), t_end=20.0, step_s=0.01),
                          tmp_path / "spec")
    out = tmp_path / "out"
    outcome = {}

    def campaign():
        with Client(scheduler, timeout="60s") as running:
            outcome["report"] = run_campaign(spec, out, client=running)

    thread = threading.Thread(target=campaign, daemon=True)
    with Client(scheduler, timeout="60s") as watcher:
        thread.start()
        twice, first = _kill_the_worker_running(watcher, lambda key: True)
        again, second = _kill_the_worker_running(watcher, lambda key: key == twice)
        once, third = _kill_the_worker_running(watcher, lambda key: key != twice)
        thread.join(timeout=400)
    assert not thread.is_alive(), "the campaign hung"
    report = outcome["report"]
    assert (report.cases, report.completed, report.errors) == (3, 2, 1)
    rows = {r["case_id"]: r for r in campaign_rows(out / "results.csv")}
    assert len(rows) == 3
    error = rows[twice.split("-")[1]]
    assert error["status"] == "error" and "died" in error["message"] and error["wall_s"] == ""
    retried = rows[once.split("-")[1]]
    assert retried["status"] == "completed" and int(retried["worker"].split(":")[1]) not in (first, second, third)


# --------------------------------------------------------------------------------------
# the fmu route
# --------------------------------------------------------------------------------------
def test_fmu_route_agrees_with_the_in_process_route(models_dir, controller16, scheduler, tmp_path, monkeypatch):
    """The same case through the built FMUs (fmpy) and in process: the co-simulation holds
    the controller's commands over each 0.02 s step, the in-process loop does not; the
    peaks agree within that (the README's co-simulation study: 5.5% at 0.02 s).  At 200 kg
    the trim flap is about 2 deg off the controller's design point: either route starting
    from the design point's commands would start with that step.  This process builds,
    trims and designs nothing: the workers do."""
    import flexase.analyses.design
    import flexase.fmi.build
    import flexase.solvers.trim
    import flexase.structure
    from distributed import Client

    def forbidden(*args, **kwargs):
        raise AssertionError("the campaign's own process built or trimmed a plant")

    for module, name in ((flexase.structure, "build_structure"), (flexase.solvers.trim, "trim"),
                         (flexase.solvers.trim, "trimmed_aircraft"),
                         (flexase.analyses.design, "design_controller_file"),
                         (flexase.fmi.build, "build_plant_fmu"), (flexase.fmi.build, "build_controller_fmu")):
        monkeypatch.setattr(module, name, forbidden)

    data = _spec(models_dir, controller16, u_g=(2.0,), t_end=2.0, step_s=0.02)
    data["grid"]["payload_kg"] = [200.0]  # off the design point (227 kg): both routes act about this trim
    with Client(scheduler, timeout="60s") as client:
        local = run_campaign(spec_from_dict(data, tmp_path / "a"), tmp_path / "a", client=client, plots=False)
        fmu_spec = spec_from_dict({**data, "campaign": {**data["campaign"], "route": "fmu"}}, tmp_path / "b")
        fmu = run_campaign(fmu_spec, tmp_path / "b", client=client, plots=False)
    assert (tmp_path / "b" / "fmu" / "FlexibleAircraft.fmu").is_file()
    (a,), (b,) = local.rows, fmu.rows
    assert a["status"] == b["status"] == "completed", (a["message"], b["message"])
    for key in ("peak_M2_change_N_m", "peak_attitude_change_deg", "peak_flap_deg"):
        assert b[key] == pytest.approx(a[key], rel=0.08), key
    assert b["peak_alpha_deg"] == pytest.approx(a["peak_alpha_deg"], abs=0.05)
    assert np.isnan(b["peak_tip_deflection_change_m"]) and np.isfinite(a["peak_tip_deflection_change_m"])


def test_no_traceback_for_an_unreachable_scheduler(models_dir, controller16, tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(f"[campaign]\nmodel = '{models_dir / 'flying_wing.toml'}'\ncontroller = '{controller16}'\n"
                    "t_end_s = 3.0\n[grid]\n[[grid.gust]]\nkind = 'darpa'\nu_g_m_s = 1.0\nt_g_s = 1.0\n")
    shutil.rmtree(tmp_path / "out", ignore_errors=True)
    assert main(["campaign", str(spec), "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "out")]) == 75
    err = capsys.readouterr().err
    assert "cannot connect" in err and "Traceback" not in err


def test_docs_document_every_spec_key():
    """docs/campaigns.md's spec tables list exactly the keys the spec reader accepts."""
    from test_model_docs import documented_tables

    from flexase.analyses.campaign.spec import SPEC_TABLES

    page = (REPO / "docs" / "campaigns.md").read_text()
    section = page[page.index("\n## Campaign spec files\n"):]
    tables = documented_tables(section)
    assert set(tables) == set(SPEC_TABLES)
    for name, (required, optional) in SPEC_TABLES.items():
        assert (tables[name]["required"], tables[name]["optional"]) == (set(required), set(optional)), name


def test_a_worker_cache_keeps_one_file_per_content_and_the_latest_plants():
    from flexase.analyses.campaign.worker import FileRef, WorkerCache

    cache = WorkerCache(plant_cache_size=2)
    first = cache.materialise(b"model", "wing.toml")
    assert first.read_bytes() == b"model" and cache.materialise(b"model", "wing.toml") == first
    assert cache.materialise(b"other", "wing.toml") != first
    assert cache.stored(FileRef.of(b"model", "wing.toml")) == first
    with pytest.raises(FileNotFoundError, match="not stored"):
        cache.stored(FileRef.of(b"never stored", "x.fmu"))
    built = []

    def build(key):
        return lambda: built.append(key) or key

    assert [cache.cached(k, build(k)) for k in ("a", "b", "a", "c")] == [("a", True), ("b", True), ("a", False),
                                                                        ("c", True)]
    assert list(cache.plants) == ["a", "c"]  # b, the least recently used, went
    assert cache.cached("b", build("b")) == ("b", True) and built == ["a", "b", "c", "b"]
    shutil.rmtree(cache.scratch)
