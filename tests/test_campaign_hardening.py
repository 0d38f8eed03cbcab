"""Issue 20, hardening round 2: each defect reproduced and its fix checked.  Most tests run
no case: the folder is checked, or every case is recorded already, before any cluster is
started (which a cluster-less run proves by not hanging and by the absence of Dask)."""

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from conftest import default_signals
from flexase.analyses.campaign import CaseResult, case_id, load_spec, run_campaign, spec_from_dict
from flexase.analyses.campaign import cluster
from flexase.analyses.campaign.engine import CampaignWarning, campaign_identity
from flexase.analyses.campaign.folder import LOCK_NAME, FolderLock
from flexase.analyses.campaign.results import COLUMNS, ResultsFile
from flexase.cli import main
from flexase.errors import ClusterError, InputError, ResourceError, SpecError


def _data(models_dir, controller, *, u_g=(1.0, 2.0, 3.0), t_end=3.0, **campaign):
    return {"campaign": {"model": str(models_dir / "flying_wing.toml"), "controller": str(controller),
                         "n_modes": 16, "step_s": 0.05, "t_end_s": t_end, **campaign},
            "grid": {"gust": [{"kind": "darpa", "u_g_m_s": list(u_g), "t_g_s": [1.0]}]}}


def _results(path) -> ResultsFile:
    """The results file of a flying-wing campaign: its station columns are those of the
    model's load measurements (M2_mid)."""
    from flexase.analyses.loads.monitor import column_names
    from flexase.analyses.loads.stations import stations_of
    from flexase.model import load_model

    stations = stations_of(load_model(Path(__file__).resolve().parents[1] / "models" / "flying_wing.toml"))
    return ResultsFile(path, column_names([n for st in stations for n in st.loads],
                                          [st.name for st in stations for _ in st.loads]))


def _toml(data) -> str:
    """A spec dict as TOML (flat values, one [[grid.gust]])."""
    def value(v):
        return json.dumps(v) if not isinstance(v, str) else repr(v).replace("\\\\", "/")
    lines = ["[campaign]", *[f"{k} = {value(v)}" for k, v in data["campaign"].items()], "[grid]",
             *[f"{k} = {value(v)}" for k, v in data["grid"].items() if k != "gust"]]
    for gust in data["grid"]["gust"]:
        lines += ["[[grid.gust]]", *[f"{k} = {value(v)}" for k, v in gust.items()]]
    return "\n".join(lines) + "\n"


def _record(spec, out, controller, ids=None):
    """Record every case of ``spec`` in ``out/results.csv`` as completed (made-up peaks):
    a run into ``out`` then has nothing to compute.  Returns the case ids in grid order."""
    identity = campaign_identity(spec, spec.model_path.read_bytes(), Path(controller).read_bytes())
    cases = spec.cases()
    all_ids = [case_id(c, identity) for c in cases]
    out.mkdir(parents=True, exist_ok=True)
    results = _results(out / "results.csv")
    for cid, case in zip(all_ids, cases):
        if ids is None or cid in ids:
            results.append(cid, case, CaseResult(status="completed", outcome="returned", message="ok",
                                                 peak_M2_change_N_m=1000.0 * case.u_g_m_s,
                                                 peak_attitude_change_deg=0.5 * case.u_g_m_s))
    results.close()
    return all_ids


# --------------------------------------------------------------------------------------
# 2, 13: results.csv is an append-only log a resume can always read
# --------------------------------------------------------------------------------------
def test_a_row_cut_inside_a_quote_hides_no_later_row(models_dir, controller16, tmp_path):
    """Issue 20.2: a row cut inside a quoted message hid every row after it (the open quote
    swallowed them), so each resume re-ran them.  Now the cut line goes to
    results.csv.damaged-1 with a warning naming file and line, and every later row counts."""
    spec = spec_from_dict(_data(models_dir, controller16), tmp_path / "spec.toml")
    out = tmp_path / "out"
    ids = _record(spec, out, controller16)
    header, first, *later = (out / "results.csv").read_text().splitlines(keepends=True)
    cut = first[:30] + ',"task failed: its worker process died while running it, on ev'
    (out / "results.csv").write_text(header + first + cut + "\n" + "".join(later))
    notes = []
    report = run_campaign(spec, out, on_warning=notes.append, plots=False)  # no case to run: no cluster
    assert (report.skipped, report.completed) == (3, 3) and [r["case_id"] for r in report.rows] == ids
    (note,) = notes
    assert f"{out / 'results.csv'}: 1 damaged row (line 3: " in note and "results.csv.damaged-1" in note
    assert (out / "results.csv.damaged-1").read_bytes() == (cut + "\n").encode()  # verbatim
    assert (out / "results.csv").read_text() == header + first + "".join(later)
    assert run_campaign(spec, out, on_warning=notes.append, plots=False).skipped == 3 and len(notes) == 1


def test_a_line_that_is_not_utf8_is_moved_aside_byte_for_byte(models_dir, controller16, tmp_path):
    """A row with a byte that is not UTF-8 (a disk error, another program) is damaged: moved
    to results.csv.damaged-1 as the very bytes it was (it was copied decoded with
    replacement characters), the line named; the other rows stay as they were."""
    spec = spec_from_dict(_data(models_dir, controller16), tmp_path / "spec.toml")
    out = tmp_path / "out"
    _record(spec, out, controller16)
    header, first, second, third = (out / "results.csv").read_bytes().splitlines(keepends=True)
    bad = second[:20] + b"\xff\xfe" + second[22:]
    (out / "results.csv").write_bytes(header + first + bad + third)
    results = _results(out / "results.csv")
    assert len(results.rows) == 2 and "line 3: not UTF-8 text (byte 21)" in results.warnings[0]
    assert (out / "results.csv.damaged-1").read_bytes() == bad
    assert (out / "results.csv").read_bytes() == header + first + third


def test_a_non_number_is_moved_aside_with_file_and_line(models_dir, controller16, tmp_path, monkeypatch):
    """Issue 20.13: 'abc' in a numeric field gave ``could not convert string to float``
    naming no file or line, and made a resume impossible.  Two damaged files in turn get
    the next free N; the warning is a CampaignWarning by default."""
    spec = spec_from_dict(_data(models_dir, controller16), tmp_path / "spec.toml")
    out = tmp_path / "out"
    _record(spec, out, controller16)
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    column = COLUMNS.index("peak_M2_change_N_m")
    fields = lines[3].rstrip("\r\n").split(",")
    fields[column] = "abc"
    (out / "results.csv").write_text("".join(lines[:3]) + ",".join(fields) + "\r\n")
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.warns(CampaignWarning, match=r"results.csv: 1 damaged row \(line 4: peak_M2_change_N_m = 'abc' "
                                             r"is not a number\) moved to .*results.csv.damaged-1"):
        with pytest.raises(ClusterError, match="cannot connect"):  # the damaged case has to run again
            run_campaign(spec, out, plots=False, scheduler="tcp://127.0.0.1:9")
    assert len(_results(out / "results.csv").rows) == 2
    with open(out / "results.csv", "a") as fh:
        fh.write(lines[3][:25])  # a row cut short
    again = _results(out / "results.csv")
    assert len(again.rows) == 2 and "line 4: " in again.warnings[0] and "damaged-2" in again.warnings[0]
    assert (out / "results.csv.damaged-2").read_bytes() == (lines[3][:25] + "\r\n").encode()


# --------------------------------------------------------------------------------------
# 3, 5, 14: the campaign folder
# --------------------------------------------------------------------------------------
def test_a_controller_npz_from_elsewhere_is_refused_not_overwritten(models_dir, controller16, tmp_path, capsys):
    """Issue 20.3: ``controller = "design"`` overwrote a controller.npz already in --out
    (then unlike the HinfController.fmu beside it).  Refused before any cluster starts, in
    a fresh folder and in one with results, and the file is left as it was."""
    data = _data(models_dir, "design")
    spec = tmp_path / "spec.toml"
    spec.write_text(_toml(data))
    mine = controller16.read_bytes()
    for name, results in (("fresh", False), ("resumed", True)):
        out = tmp_path / name
        out.mkdir()
        (out / "controller.npz").write_bytes(mine)
        if results:
            _results(out / "results.csv").start()
        assert main(["campaign", str(spec), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"{out / 'controller.npz'}: exists" in err and "another --out" in err and err.count("\n") <= 2
        assert (out / "controller.npz").read_bytes() == mine
    # a record that does not match the file's content is not the campaign's either
    out = tmp_path / "resumed"
    from flexase.analyses.campaign.engine import _controller_record

    loaded = load_spec(spec)
    (out / "controller.json").write_text(json.dumps({**_controller_record(loaded, loaded.model_path.read_bytes()),
                                                    "sha256": {"controller.npz": "0" * 64}}))
    with pytest.raises(InputError, match="was not made from this campaign's files"):
        run_campaign(loaded, out, scheduler="tcp://127.0.0.1:9")  # refused before connecting
    assert (out / "controller.npz").read_bytes() == mine


def test_an_fmu_from_elsewhere_is_refused(models_dir, controller16, tmp_path):
    """Issue 20.3 for the fmu route: an FMU in DIR/fmu/ without its record, in a fresh
    folder or beside results.csv, is refused before any case and left as it was."""
    data = _data(models_dir, controller16, route="fmu")
    spec = spec_from_dict(data, tmp_path / "spec.toml")
    for name, results in (("fresh", False), ("resumed", True)):
        out = tmp_path / name
        (out / "fmu").mkdir(parents=True)
        (out / "fmu" / "FlexibleAircraft.fmu").write_bytes(b"someone else's FMU")
        if results:
            _results(out / "results.csv").start()
            (out / "fmu" / "source.json").write_text("{}")
        with pytest.raises(InputError, match="FlexibleAircraft.fmu: exists"):  # not a ClusterError: no connect
            run_campaign(spec, out, scheduler="tcp://127.0.0.1:9")
        assert (out / "fmu" / "FlexibleAircraft.fmu").read_bytes() == b"someone else's FMU"


def test_a_worker_pool_that_goes_away_is_a_cluster_fault_not_a_wait(monkeypatch):
    """Issue 20.6: a wait for cases with no worker left ends after WORKER_TIMEOUT_S with a
    ClusterError, the case unrecorded (here 2 s)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=0, processes=False, protocol="tcp://", dashboard_address=None,
                      host="127.0.0.1") as empty, Client(empty) as client:
        future = client.submit(sum, [1, 2], pure=False)
        with pytest.raises(ClusterError, match="no worker for 2 s while cases were pending"):
            cluster.wait_any(client, [future], "the campaign", timeout_s=2.0)


def test_one_campaign_per_folder_and_a_dead_owner_s_lock_is_taken_over(models_dir, controller16, tmp_path):
    """Issue 20.5: two campaigns on one --out both ran every case (24 rows for 12 ids).  A
    live owner (another process holding the lock) is refused with its PID; once it is
    SIGKILLed its lock file (still naming it) is taken over."""
    spec = spec_from_dict(_data(models_dir, controller16), tmp_path / "spec.toml")
    out = tmp_path / "out"
    _record(spec, out, controller16)
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom flexase.analyses.campaign.folder "
                               "import FolderLock\nFolderLock(sys.argv[1]).acquire()\nprint('held', flush=True)\n"
                               "time.sleep(600)\n", str(out)], stdout=subprocess.PIPE, text=True,
                              preexec_fn=default_signals)
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(InputError, match=f"another campaign \\(PID {holder.pid}\\) is running in this folder"):
            run_campaign(spec, out, plots=False)
        spec_file = tmp_path / "spec.toml"
        spec_file.write_text(_toml(_data(models_dir, controller16)))
        assert main(["campaign", str(spec_file), "--out", str(out)]) == 2
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
    assert (out / LOCK_NAME).read_text().strip() == str(holder.pid)  # stale: its owner is dead
    report = run_campaign(spec, out, plots=False)
    assert report.skipped == 3 and len(_results(out / "results.csv").rows) == 3
    with FolderLock(out):  # released at the end of the run
        pass


def test_outputs_are_checked_before_the_first_case(models_dir, controller16, tmp_path, capsys, monkeypatch):
    """Issue 20.14: a folder at DIR/results.csv failed after the first case; one at
    DIR/loads_envelope.png after all of them (exit 2, no summary); a full disk while
    plotting named no file.  The first two are refused before any cluster starts; the
    plot error names the file and says the rows are kept."""
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(_toml(_data(models_dir, controller16)))
    for name in ("results.csv", "loads_envelope.png"):
        out = tmp_path / name.replace(".", "_")
        (out / name).mkdir(parents=True)
        assert main(["campaign", str(spec_file), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert str(out / name) in err and "folder" in err and "cases" in err.splitlines()[0]
        assert err.count("\n") == 2 and (name == "results.csv" or not (out / "results.csv").is_file())
    out = tmp_path / "full"
    spec = load_spec(spec_file)
    _record(spec, out, controller16)
    import matplotlib.figure

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", full)
    with pytest.raises(InputError) as err:
        run_campaign(spec, out)
    assert f"{out / 'loads_envelope.png'}: cannot write the plot (No space left on device)" in str(err.value)
    assert len(_results(out / "results.csv").rows) == 3


# --------------------------------------------------------------------------------------
# 6, 10: every connect and wait on a scheduler is bounded
# --------------------------------------------------------------------------------------
def _listener(respond):
    """A TCP server on 127.0.0.1 that calls ``respond(connection)`` for each connection."""
    server = socket.create_server(("127.0.0.1", 0))
    held = []

    def serve():
        while True:
            try:
                connection, _ = server.accept()
            except OSError:
                return
            held.append(connection)
            respond(connection)

    threading.Thread(target=serve, daemon=True).start()
    return server, held


@pytest.mark.parametrize("service", ["silent", "garbage", "http"])
def test_a_port_that_is_not_a_scheduler_fails_in_bounded_time(models_dir, controller16, tmp_path, capsys,
                                                             monkeypatch, service):
    """Issue 20.6: a silent listener hung for 400 s, an HTTP server for 60 s, a service
    answering garbage made Dask try to allocate 3 EiB.  Each is one line and exit 75
    within the connect timeout (here 2 s)."""
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2.0)
    if service == "http":
        class Quiet(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

        server = ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        port, stop = server.server_address[1], server.shutdown
    else:
        send = (lambda c: None) if service == "silent" else (lambda c: c.sendall(b"\xff" * 64 + b"\x00" * 64))
        server, _ = _listener(send)
        port, stop = server.getsockname()[1], server.close
    spec = tmp_path / "spec.toml"
    spec.write_text(_toml(_data(models_dir, controller16)))
    try:
        assert main(["campaign", str(spec), "--scheduler", f"tcp://127.0.0.1:{port}", "--out",
                     str(tmp_path / "out")]) == 75
    finally:
        stop()
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith(f"flexase: error: --scheduler tcp://127.0.0.1:{port}: cannot connect")
    assert not any("Traceback" in line for line in err) and len(err) == 2  # the plan, then the error
    assert _results(tmp_path / "out" / "results.csv").rows == {}


def test_a_scheduler_without_workers_is_reported_not_waited_for(models_dir, controller16, tmp_path, capsys,
                                                                monkeypatch):
    """Issue 20.6: a real scheduler with no workers waited forever, silently."""
    from distributed import LocalCluster

    monkeypatch.setattr(cluster, "WORKER_TIMEOUT_S", 2.0)
    spec = tmp_path / "spec.toml"
    spec.write_text(_toml(_data(models_dir, controller16)))
    with LocalCluster(n_workers=0, processes=False, protocol="tcp://", dashboard_address=None,
                      host="127.0.0.1") as empty:
        assert main(["campaign", str(spec), "--scheduler", empty.scheduler_address, "--out",
                     str(tmp_path / "out")]) == 75
    err = capsys.readouterr().err
    assert "no worker joined within 2 s" in err and "Traceback" not in err


@pytest.mark.parametrize("address, reason", [("ucx://127.0.0.1:1", "only tcp://host:port"),
                                             ("tcp://127.0.0.1", "expected tcp://host:port"),
                                             ("inproc://x", "only tcp://host:port")])
def test_a_scheduler_address_of_another_protocol_is_bad_input(models_dir, controller16, tmp_path, capsys,
                                                              address, reason):
    """Issue 20.10: ``--scheduler ucx://127.0.0.1:1`` gave a TypeError traceback."""
    spec = tmp_path / "spec.toml"
    spec.write_text(_toml(_data(models_dir, controller16)))
    assert main(["campaign", str(spec), "--scheduler", address, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert reason in err and "Traceback" not in err


# --------------------------------------------------------------------------------------
# 7, 8, 9: grid size, steps and memory bounded before any case
# --------------------------------------------------------------------------------------
def test_a_huge_grid_is_refused_before_it_is_expanded(models_dir, controller16, tmp_path, monkeypatch):
    """Issue 20.7: 10^6 cases were accepted and started; a spec of 10^8 cases took 2.6 GB
    before a MemoryError.  The count comes from the list lengths, against
    FLEXASE_MAX_POINTS (1000 by default), before any list is validated or case made."""
    data = _data(models_dir, controller16)
    data["grid"]["payload_kg"] = [float(p) for p in range(100)]
    data["grid"]["airspeed_m_s"] = [12.2 + 0.01 * i for i in range(100)]
    data["grid"]["gust"][0]["u_g_m_s"] = [1.0] * 10_000  # 10^8 cases
    with pytest.raises(ResourceError, match=r"100,000,000 points is beyond the limit of 1,000 points "
                                            r"\(FLEXASE_MAX_POINTS\)"):
        spec_from_dict(data, tmp_path / "spec.toml")
    data["grid"]["gust"][0]["u_g_m_s"] = [1.0]
    data["grid"]["payload_kg"] = [0.0, 100.0]
    data["grid"]["airspeed_m_s"] = [12.2 + 0.01 * i for i in range(501)]  # 1002 cases
    with pytest.raises(ResourceError, match="1,002 points"):
        spec_from_dict(data, tmp_path / "spec.toml")
    monkeypatch.setenv("FLEXASE_MAX_POINTS", "2000")
    assert len(spec_from_dict(data, tmp_path / "spec.toml").cases()) == 1002


@pytest.mark.parametrize("campaign, error, words", [
    ({"t_end_s": 1e7, "step_s": 0.02}, ResourceError, "500,000,000 steps is beyond the limit of 1,000,000"),
    ({"step_s": 5e-324}, ResourceError, "step is below 1e-06 s"),
    ({"n_modes": 1_000_000}, SpecError, "campaign.n_modes: 1000000 modes: the model has"),
])
def test_a_case_beyond_the_step_and_mode_limits_is_refused_on_the_spec(models_dir, controller16, tmp_path, capsys,
                                                                      campaign, error, words):
    """Issue 20.8: ``t_end_s = 1e7`` ran until killed, ``step_s = 5e-324`` made an
    OverflowError row of every case, ``n_modes = 10^6`` an error row of every case (exit 0)."""
    data = _data(models_dir, controller16)
    data["campaign"].update(campaign)
    with pytest.raises(error, match=words):
        spec_from_dict(data, tmp_path / "spec.toml")
    spec = tmp_path / "spec.toml"
    spec.write_text(_toml(data))
    assert main(["campaign", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert words.split(":")[-1].strip() in err and err.count("\n") == 1 and not (tmp_path / "out").exists()


def test_cosim_refuses_a_subnormal_step_in_one_line(capsys):
    """Issue 20.9: ``flexase cosim --step 5e-324 --t-end 1`` gave an OverflowError traceback."""
    assert main(["cosim", "--step", "5e-324", "--t-end", "1"]) == 2
    err = capsys.readouterr().err
    assert "step is below 1e-06 s" in err and err.count("\n") == 1
    assert main(["cosim", "--step", "1e-5", "--t-end", "1e6"]) == 2
    assert "FLEXASE_MAX_STEPS" in capsys.readouterr().err


# --------------------------------------------------------------------------------------
# 11, 12, 15, 16: silently wrong or unclear
# --------------------------------------------------------------------------------------
def test_a_trim_outside_the_validity_envelope_fails(models_dir, tmp_path, capsys):
    """Issue 20.11: with cl_alpha = 0.01 the trim 'converged' at alpha 84 deg and flap
    260 deg (exit 0), and stability exited 0 on it.  Now a failed trim naming the limit
    (exit 1), its flap wrapped to (-180, 180]."""
    import re

    text = re.sub(r"cl_alpha = [0-9.]+", "cl_alpha = 0.01", (models_dir / "flying_wing.toml").read_text())
    model = tmp_path / "weak_lift.toml"
    model.write_text(text)
    assert main(["trim", str(model), "--n-modes", "16", "--json"]) == 1
    captured = capsys.readouterr()
    report = json.loads(captured.out.strip().splitlines()[-1])
    assert report["converged"] is False and "outside the model's range of validity: angle of attack" in \
        report["message"] and "beyond 15 deg" in report["message"]
    assert -180.0 < report["flap_deg"] <= 180.0 and -180.0 < report["pitch_deg"] <= 180.0
    assert abs(report["alpha_deg"]) > 15.0
    assert main(["stability", str(model), "--n-modes", "16"]) == 1
    assert "range of validity" in capsys.readouterr().err


def test_angles_are_wrapped_to_the_half_open_interval():
    from flexase.solvers.trim import wrap_deg

    assert [wrap_deg(a) for a in (339.7, 180.0, -180.0, 540.0, -539.0, 0.0, 4.25)] == \
        pytest.approx([-20.3, 180.0, 180.0, 180.0, -179.0, 0.0, 4.25])


def test_a_plot_goes_exactly_where_asked(models_dir, tmp_path, capsys):
    """Issue 20.12: ``--plot PATH`` without .png wrote PATH.png; ``--plot /dev/full`` exited
    0 and created /dev/full.png."""
    target = tmp_path / "vg"
    args = ["flutter", str(models_dir / "goland.toml"), "--points", "3", "--n-modes", "6", "--v-min", "100",
            "--v-max", "150"]
    assert main([*args, "--plot", str(target)]) == 0
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not (tmp_path / "vg.png").exists()
    capsys.readouterr()
    if Path("/dev/full").exists():
        assert main([*args, "--plot", "/dev/full"]) == 2
        assert "/dev/full: No space left on device" in capsys.readouterr().err
        assert not Path("/dev/full.png").exists()


def test_a_fifo_model_and_a_byte_order_mark(models_dir, controller16, tmp_path):
    """Issue 20.15: a FIFO as campaign.model was "no such file"; a UTF-8 BOM at the start
    of a TOML file gave "Invalid statement (line 1, column 1)"."""
    fifo = tmp_path / "model.toml"
    os.mkfifo(fifo)
    data = _data(models_dir, controller16)
    data["campaign"]["model"] = str(fifo)
    with pytest.raises(SpecError, match="is not a regular file"):
        spec_from_dict(data, tmp_path / "spec.toml")
    spec = tmp_path / "bom.toml"
    spec.write_bytes(b"\xef\xbb\xbf" + _toml(_data(models_dir, controller16)).encode())
    assert len(load_spec(spec).cases()) == 3
    from flexase.model import load_model

    bom_model = tmp_path / "bom_model.toml"
    bom_model.write_bytes(b"\xef\xbb\xbf" + (models_dir / "goland.toml").read_bytes())
    assert load_model(bom_model).name == load_model(models_dir / "goland.toml").name


def test_trim_of_none_and_a_subnormal_response(models_dir, capsys):
    """Issue 20.16: ``flexase.trim(None)`` raised a raw TypeError; ``response --t-end
    5e-324`` reported a "non-finite linear solve"."""
    import flexase

    with pytest.raises(InputError, match="model = None: expected a file name"):
        flexase.trim(None)
    assert main(["response", str(models_dir / "flying_wing.toml"), "--n-modes", "16", "--t-end", "5e-324"]) == 2
    err = capsys.readouterr().err
    assert "t_end is below 1e-06 s" in err and "non-finite" not in err


def test_a_case_beyond_the_memory_limit_is_refused_on_the_spec(models_dir, controller16, tmp_path, monkeypatch):
    """Issue 20.7-8: memory, like steps, is bounded on the spec: a case keeps its closed
    loop's trajectory, (4 n_modes + 7) values per step (71 for 16 modes: 900,001 rows of
    71 x 8 + 150 bytes = 646 MB)."""
    monkeypatch.setenv("FLEXASE_MEMORY_LIMIT_MB", "100")
    data = _data(models_dir, controller16, t_end=9000.0)
    data["campaign"]["step_s"] = 0.01
    with pytest.raises(ResourceError, match=r"\(71 values per step\): needs about 646 MB of memory, beyond the "
                                            r"limit of 105 MB \(FLEXASE_MEMORY_LIMIT_MB"):
        spec_from_dict(data, tmp_path / "spec.toml")
    monkeypatch.setenv("FLEXASE_MEMORY_LIMIT_MB", "1000")
    assert len(spec_from_dict(data, tmp_path / "spec.toml").cases()) == 3


def test_a_preparation_task_s_own_error_is_not_a_cluster_fault(monkeypatch):
    """A design or FMU build that fails on its worker is that task's failure (exit 1 or 2);
    only Dask's own errors, or a worker dying on every retry, are cluster faults (exit 75)."""
    from distributed import KilledWorker
    from distributed.client import FutureCancelledError

    from flexase.analyses.campaign import engine
    from flexase.errors import DesignFailed

    class Failing:
        def __init__(self, exc):
            self.exc = exc

        def result(self):
            raise self.exc

    monkeypatch.setattr(engine, "wait_any", lambda *args, **kwargs: None)
    with pytest.raises(DesignFailed, match="no stabilising"):
        engine._result(None, Failing(DesignFailed("no stabilising controller")), "the controller design")
    with pytest.raises(InputError, match="bad file"):
        engine._result(None, Failing(InputError("bad file")), "the FMUs")
    with pytest.raises(ClusterError, match="waiting for the FMUs: FutureCancelledError"):
        engine._result(None, Failing(FutureCancelledError("build-1", "scheduler-connection-lost")), "the FMUs")
    with pytest.raises(ClusterError, match="died on every retry"):
        worker = type("Worker", (), {"address": "tcp://127.0.0.1:1"})()
        engine._result(None, Failing(KilledWorker("build-1", worker, 3)), "the FMUs")


def test_every_command_reports_a_cluster_fault_in_one_line_with_exit_75(monkeypatch, capsys):
    """gust-boundary and reproduce run campaigns too: a cluster fault from any command is one
    line and exit 75, not an internal error."""
    import flexase.cli.structure as structure

    def lost(args):
        raise ClusterError("the campaign: the scheduler at tcp://127.0.0.1:1 was lost")

    monkeypatch.setattr(structure, "cmd_modes", lost)
    assert main(["modes", "models/goland.toml"]) == 75
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("flexase: error: the campaign: the scheduler")


def test_a_record_without_a_hash_table_is_refused_not_a_crash(tmp_path):
    """A damaged ``controller.json`` (its sha256 not a table) is a foreign file: refused."""
    from flexase.analyses.campaign.folder import owned_file

    (tmp_path / "controller.npz").write_bytes(b"not ours")
    (tmp_path / "controller.json").write_text(json.dumps({"sha256": "abc"}))
    with pytest.raises(InputError, match="controller.npz: exists and"):
        owned_file(tmp_path / "controller.npz", tmp_path / "controller.json", {"model": "x"})


def test_a_client_that_connects_after_the_deadline_is_closed(monkeypatch):
    """connect() gives up at its deadline while Client() may still be connecting in its
    thread; a Client made after that is closed, not left open with nobody to close it."""
    import time

    import distributed

    made, closed = threading.Event(), threading.Event()

    class SlowClient:
        def __init__(self, address, timeout):
            time.sleep(2.6)  # beyond connect's deadline (timeout_s + 2 s)
            made.set()

        def close(self):
            closed.set()

    monkeypatch.setattr(distributed, "Client", SlowClient)
    with socket.socket() as listener:  # accepts connections and never answers
        listener.bind(("127.0.0.1", 0))
        listener.listen(4)
        with pytest.raises(ClusterError, match="no Dask scheduler answered within 0.1 s"):
            cluster.connect(f"tcp://127.0.0.1:{listener.getsockname()[1]}", timeout_s=0.1)
    assert made.wait(5.0) and closed.wait(5.0)


def test_a_refused_connection_is_reported_at_once(monkeypatch):
    """Nothing listening at the address: connect() says so without waiting for the Client,
    which retries a refused address until its timeout (here one that waits until
    released)."""
    import distributed

    release = threading.Event()

    class RetryingClient:
        def __init__(self, address, timeout):
            release.wait(30.0)
            raise OSError("timed out")

    monkeypatch.setattr(distributed, "Client", RetryingClient)
    with socket.socket() as probe:  # a port that was free a moment ago
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    try:
        with pytest.raises(ClusterError, match=f"connection refused: nothing listens on 127.0.0.1:{port}"):
            cluster.connect(f"tcp://127.0.0.1:{port}", timeout_s=5.0)
    finally:
        release.set()
