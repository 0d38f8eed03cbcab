"""The FMUs in hosts that are not Python: the FMI Compliance Checker, a C host of our own
(also under valgrind), a Python without numpy; fmpy results unchanged by the patch.

Every host runs as a separate process with ``LD_PRELOAD`` and ``PYTHONPATH`` unset, as a
user's C program would.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from flexase.cli import main as flexase_main
from flexase.fmi.build import build_plant_fmu
from flexase.fmi.cosim import cosimulate

REPO = Path(__file__).resolve().parents[1]
FMUCHECK = Path(os.environ.get("FLEXASE_FMUCHECK", REPO.parent / "shared" / "tools" / "fmuCheck.linux64"))
C_HOST_SOURCE = REPO / "tests" / "c_host" / "fmi_host.c"
MAIN_JOB_GUST = {"u_g_m_s": 0.2, "t_g_s": 1.0}  # the README's main job
LINUX64 = sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")

pytestmark = pytest.mark.skipif(not LINUX64, reason="the FMU binaries are linked for linux64 only")


def host_env(**extra) -> dict:
    """The environment of a C host: no LD_PRELOAD, no PYTHONPATH."""
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    env["OPENBLAS_NUM_THREADS"] = "1"
    env.update(extra)
    return env


def unpack(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder)
    return folder


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    """``python build_fmu.py --out dist`` (the controller designed by the build)."""
    out = tmp_path_factory.mktemp("host_dist")
    run = subprocess.run([sys.executable, str(REPO / "build_fmu.py"), "--out", str(out)],
                         capture_output=True, text=True, cwd=REPO, timeout=600)
    assert run.returncode == 0, run.stderr
    return out


@pytest.fixture(scope="module")
def python_host_dist(dist, tmp_path_factory) -> Path:
    """The same FMUs as pythonfmu writes them (``--python-host-only``)."""
    out = tmp_path_factory.mktemp("python_host_dist")
    run = subprocess.run([sys.executable, str(REPO / "build_fmu.py"), "--out", str(out),
                          "--controller", str(dist / "controller.npz"), "--python-host-only"],
                         capture_output=True, text=True, cwd=REPO, timeout=600)
    assert run.returncode == 0, run.stderr
    return out


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler (cc) on this machine: the C host cannot be built")
    exe = tmp_path_factory.mktemp("c_host") / "fmi_host"
    run = subprocess.run([compiler, "-std=c11", "-O1", "-Wall", "-Wextra", "-o", str(exe),
                          str(C_HOST_SOURCE), "-ldl"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    return exe


@pytest.fixture(scope="module")
def unpacked(dist, tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("unpacked")
    return (unpack(dist / "FlexibleAircraft.fmu", folder / "plant"),
            unpack(dist / "HinfController.fmu", folder / "controller"))


def fmucheck(fmu: Path, out_csv: Path, **env) -> subprocess.CompletedProcess:
    if not FMUCHECK.is_file():
        pytest.skip(f"the FMI Compliance Checker is not at {FMUCHECK} (set FLEXASE_FMUCHECK)")
    return subprocess.run([str(FMUCHECK), "-h", "0.01", "-s", "10", "-o", str(out_csv), str(fmu)],
                          capture_output=True, text=True, env=host_env(**env), timeout=900)


def read_rows(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = [h.strip('"') for h in rows[0]]
    return header, np.array([[float(x) for x in r] for r in rows[1:]])


# ------------------------------------------------------------------------------ checker
@pytest.mark.parametrize("name", ["HinfController", "FlexibleAircraft"])
def test_compliance_checker_simulates_both_fmus_cleanly(dist, tmp_path, name):
    run = fmucheck(dist / f"{name}.fmu", tmp_path / "out.csv")
    summary = run.stdout + run.stderr
    assert run.returncode == 0, summary[-3000:]
    assert re.search(r"FMU reported:\s+0 warning\(s\) and error\(s\)", summary), summary[-3000:]
    assert re.search(r"Checker reported:\s+0 Warning\(s\)\s+0 Error\(s\)", summary), summary[-3000:]
    assert "Simulation finished successfully at time 10" in summary
    header, data = read_rows(tmp_path / "out.csv")
    assert data[-1, 0] == pytest.approx(10.0) and np.all(np.isfinite(data))
    md = {v.name: v for v in read_model_description(str(dist / f"{name}.fmu")).modelVariables}
    if name == "HinfController":
        # inputs held at their start values, the design point y0: u = u0 throughout, to the
        # bit (start values are written with an exact round trip)
        for j, col in enumerate(header[1:], start=1):
            assert np.all(data[:, j] == float(md[f"u0.{col}"].start)), col
    else:
        # a host that sets nothing: the inputs' starts are the trim of the default
        # parameters, so the plant stays at its trim (measured: v2 within 1.3e-12 m/s over 10 s)
        v2 = data[:, header.index("v2_mid")]
        assert abs(v2[0] - 12.2) < 0.2
        for name in ("v2_mid", "v3_mid", "M2_mid", "pitch_deg"):
            col = data[:, header.index(name)]
            assert np.ptp(col) < 1e-9 * (1.0 + abs(col[0])), name


def test_fmus_as_pythonfmu_writes_them_do_not_load_in_the_checker(python_host_dist, tmp_path):
    """The case of the issue: without the link to libpython a C host cannot load the binary."""
    run = fmucheck(python_host_dist / "HinfController.fmu", tmp_path / "out.csv")
    assert "undefined symbol" in run.stdout + run.stderr


def test_the_fmus_record_the_python_they_need(dist):
    import numpy
    import scipy

    for name, packages in (("HinfController", {"numpy": numpy.__version__}),
                           ("FlexibleAircraft", {"numpy": numpy.__version__, "scipy": scipy.__version__})):
        with zipfile.ZipFile(dist / f"{name}.fmu") as zf:
            record = json.loads(zf.read("resources/python_env.json"))
            assert {"resources/pyfmu_host.py", "resources/pyfmu_checks.py"} <= set(zf.namelist())
        assert record["python"]["version"] == platform.python_version()
        assert record["packages"] == packages and record["linked"] is True
        assert Path(record["python"]["library"]).is_file()
        description = read_model_description(str(dist / f"{name}.fmu")).description
        minor = ".".join(platform.python_version().split(".")[:2])
        assert f"Runs in CPython {minor}" in description and "numpy " + numpy.__version__ in description


# ------------------------------------------------------------------------------- C host
def test_c_host_runs_the_closed_loop_like_fmpy(c_host, unpacked, dist, tmp_path):
    """Both FMUs in one C process, connected by name: a 2 s DARPA gust, both freed, exit 0;
    the trajectory equals fmpy's co-simulation of the same FMUs bit for bit."""
    plant, controller = unpacked
    out = tmp_path / "c_host.csv"
    sets = [a for k, v in MAIN_JOB_GUST.items() for a in ("--set", f"{k}={v}")]
    run = subprocess.run([str(c_host), "--step", "0.01", "--t-end", "2", "--csv", str(out), *sets,
                          str(plant), str(controller)], capture_output=True, text=True,
                         env=host_env(), timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "connected 4 plant outputs -> controller inputs, 4 controller outputs -> plant inputs" in run.stdout
    assert "closed loop done: 200 steps" in run.stdout
    header, data = read_rows(out)
    ref = cosimulate(dist / "FlexibleAircraft.fmu", dist / "HinfController.fmu", step=0.01, t_end=2.0,
                     gust=MAIN_JOB_GUST, start_at_trim=True)
    assert ref.completed and len(ref) == len(data) == 201
    for j, name in enumerate(header):
        np.testing.assert_array_equal(data[:, j], ref[name], err_msg=name)
    flap = data[:, header.index("flap_symmetric_deg")]
    assert np.ptp(flap) > 1e-3  # the controller acts on the gust


def test_c_host_reads_every_input_start_back_after_initialisation(c_host, unpacked):
    """A C host that sets nothing: each input of both FMUs holds its model-description start."""
    plant, controller = unpacked
    run = subprocess.run([str(c_host), "--inputs-after-init", str(plant), str(controller)],
                         capture_output=True, text=True, env=host_env(), timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    rows = [line.split() for line in run.stdout.splitlines() if line.startswith("input ")]
    roles = {}
    for _, role, name, _, start, _, value in rows:
        assert float(start) == float(value), (role, name, start, value)
        roles.setdefault(role, []).append(name)
    assert roles["plant"] == ["flap_symmetric_deg", "flap_differential_deg", "thrust_symmetric_N",
                              "thrust_differential_N", "gust_velocity_m_s"]
    assert len(roles["controller"]) == 4
    assert "differ from it" not in run.stdout  # the starts are the trim: no warning


def test_c_host_survives_bad_references_and_steps_as_a_clean_run(c_host, unpacked, tmp_path):
    """fmi2Get/Set Real/Integer/Boolean/String on reference 9999 and on a reference of
    another type, on both FMUs, before and after initialisation: never fatal, each logged
    as an error; the 100 steps after them equal a clean run bit for bit."""
    plant, controller = unpacked
    runs = {}
    for mode in ("clean", "hostile"):
        out = tmp_path / f"{mode}.csv"
        extra = ["--hostile"] if mode == "hostile" else []
        run = subprocess.run([str(c_host), "--step", "0.01", "--t-end", "1", "--csv", str(out), *extra,
                              str(plant), str(controller)], capture_output=True, text=True,
                             env=host_env(), timeout=600)
        assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
        assert "closed loop done: 100 steps" in run.stdout
        runs[mode] = (run.stdout, out.read_bytes())
    log = runs["hostile"][0]
    statuses = re.findall(r"^hostile (\w+) (\w+) (fmi2\w+)\(vr \d+\) -> (\w+)$", log, re.M)
    assert len(statuses) == 2 * 2 * 2 * 8  # FMUs x phases x (unknown, other type) x calls
    assert {s[-1] for s in statuses} == {"OK"}  # pythonfmu 0.7 gives OK or fatal; never fatal
    errors = [line for line in log.splitlines() if line.startswith("[log ") and " Error " in line]
    assert len(errors) == len(statuses)  # one logged error per bad call
    assert sum("value reference 9999" in e for e in errors) == len(statuses) // 2
    assert runs["hostile"][1] == runs["clean"][1]
    assert not [line for line in runs["clean"][0].splitlines() if " Error " in line]


def coarse_flying_wing(path: Path) -> Path:
    """The flying wing with a fifth of the elements (same names): a cheap plant that the
    designed controller connects to."""
    text = (REPO / "models" / "flying_wing.toml").read_text()
    text = re.sub(r"(elements\s*=\s*)(\d+)", lambda m: f"{m.group(1)}{int(m.group(2)) // 5}", text)
    text = re.sub(r"(index\s*=\s*)(\d+)", lambda m: f"{m.group(1)}{int(m.group(2)) // 5}", text)
    path.write_text(text)
    return path


FMU_CODE = re.compile(r"FlexibleAircraft\.so|HinfController\.so|PySlaveInstance|pythonfmu::|"
                      r"finalizePythonInterpreter|onLibraryUnload|\bfmi2[A-Z]\w+")
MEMORY_ERROR = re.compile(r"^(Invalid (read|write|free)|Mismatched free|Source and destination overlap)")


def memory_errors_in_fmu_code(log: str) -> tuple[list[str], int]:
    """valgrind errors (invalid read/write/free) with a frame in the FMU binaries, and the
    number of such errors elsewhere (e.g. ld.so's word-wise strncmp)."""
    blocks, current = [], []
    for line in log.splitlines():
        text = re.sub(r"^==\d+==\s?", "", line)
        if not text.strip():
            if current:
                blocks.append(current)
            current = []
        else:
            current.append(text)
    if current:
        blocks.append(current)
    errors = [b for b in blocks if MEMORY_ERROR.match(b[0])]
    ours = ["\n".join(b) for b in errors if any(FMU_CODE.search(t) for t in b)]
    return ours, len(errors) - len(ours)


def test_c_host_under_valgrind_has_no_memory_errors_in_the_fmus(c_host, dist, tmp_path):
    """Both FMUs loaded, stepped, freed and the process ended under valgrind's memcheck: no
    invalid read or write in the FMU binaries (pythonfmu's exit path had one).  A coarse
    copy of the flying wing keeps the run short (valgrind runs Python ~100x slower)."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed (.ci/run installs it with apt-get where it can)")
    plant_fmu = build_plant_fmu(coarse_flying_wing(tmp_path / "coarse_wing.toml"), tmp_path / "coarse")
    plant = unpack(plant_fmu, tmp_path / "plant")
    controller = unpack(dist / "HinfController.fmu", tmp_path / "controller")
    log = tmp_path / "valgrind.log"
    run = subprocess.run([valgrind, "--undef-value-errors=no", "--leak-check=no", "--num-callers=40",
                          f"--log-file={log}", str(c_host), "--step", "0.01", "--t-end", "0.02",
                          "--set", "n_modes=8", str(plant), str(controller)],
                         capture_output=True, text=True, timeout=1800,
                         # the numpy path: numba's LLVM under valgrind takes many minutes to load
                         # (the compiled kernels run in the C host of the tests above)
                         env=host_env(PYTHONMALLOC="malloc", FLEXASE_NUMBA="0"))
    text = log.read_text()
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:] + text[-3000:]
    assert "closed loop done: 2 steps" in run.stdout and "ERROR SUMMARY" in text
    ours, others = memory_errors_in_fmu_code(text)
    assert ours == [], "\n\n".join(ours)


def test_memory_error_filter_finds_an_error_in_the_fmu_binary():
    """The filter above on pythonfmu's exit-path error as valgrind 3.19 reported it for the
    unlinked plant FMU (LD_PRELOAD of libpython, same C host), and on ld.so's strncmp."""
    log = "\n".join([
        "==18812== Invalid read of size 8",
        "==18812==    at 0x4023C6C: strncmp (strcmp-sse2.S:160)",
        "==18812==    by 0x4004BEE: is_dst (dl-load.c:216)",
        "==18812==  Address 0x7b67091 is 1 bytes inside a block of size 8 alloc'd",
        "==18812== ",
        "==18812== Invalid read of size 4",
        "==18812==    at 0x5508865: finalizePythonInterpreter (in /tmp/u/plant/binaries/linux64/"
        "FlexibleAircraft.so)",
        "==18812==    by 0x4001129: _dl_call_fini (dl-call_fini.c:43)",
        "==18812==    by 0x400486D: _dl_fini (dl-fini.c:114)",
        "==18812==  Address 0x5103bf8 is 8 bytes inside a block of size 128 free'd",
        "==18812==    at 0x484499B: operator delete(void*, unsigned long) (in /usr/libexec/valgrind/"
        "vgpreload_memcheck-amd64-linux.so)",
        "==18812== "])
    ours, others = memory_errors_in_fmu_code(log)
    assert len(ours) == 1 and "finalizePythonInterpreter" in ours[0] and others == 1


# ------------------------------------------------------------------- Python environments
@pytest.fixture(scope="module")
def empty_venv(tmp_path_factory) -> Path:
    """A virtual environment of this Python without numpy or anything else."""
    env = tmp_path_factory.mktemp("empty_venv") / "venv"
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", "--without-pip", str(env)], check=True, timeout=300)
    return env


def test_a_python_without_numpy_gets_a_clear_error_not_a_crash(c_host, unpacked, empty_venv):
    plant, controller = unpacked
    run = subprocess.run([str(c_host), "--t-end", "0.02", str(plant), str(controller)],
                         capture_output=True, text=True, timeout=300,
                         env=host_env(FLEXASE_FMU_PYTHON_ENV=str(empty_venv)))
    assert run.returncode == 2, (run.returncode, run.stdout[-2000:], run.stderr[-2000:])
    assert "plant: fmi2Instantiate returned NULL" in run.stderr
    fatal = [ln for ln in run.stdout.splitlines() if ln.startswith("[log plant Fatal")]
    assert fatal, run.stdout
    for text in (run.stdout, run.stderr):  # logged, and on stderr for a host with logging off
        assert "cannot import numpy, scipy" in text
        assert "FLEXASE_FMU_PYTHON_ENV" in text and "PYTHONPATH" in text
        assert f"built with Python {platform.python_version()}" in text


def test_the_recorded_environment_serves_a_host_whose_python_lacks_numpy(dist, empty_venv, tmp_path):
    """With the empty environment first on PATH the embedded Python is that environment
    (no numpy); the FMU then uses the site-packages recorded at build time."""
    path = f"{empty_venv / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}"
    run = fmucheck(dist / "HinfController.fmu", tmp_path / "out.csv", PATH=path)
    assert run.returncode == 0 and re.search(r"0 Warning\(s\)\s+0 Error\(s\)", run.stdout + run.stderr), \
        (run.stdout + run.stderr)[-3000:]


# ------------------------------------------------------------------- fmpy unchanged
def test_fmpy_results_are_unchanged_by_the_link(dist, python_host_dist, tmp_path, capsys):
    """The README's main job (its gust, step and FMUs; 2 s instead of 20) gives a
    byte-identical co-simulation CSV with linked and with unlinked FMUs."""
    csvs = []
    for folder, label in ((dist, "linked"), (python_host_dist, "pythonfmu")):
        out = tmp_path / label
        status = flexase_main(["cosim", "--plant", str(folder / "FlexibleAircraft.fmu"),
                               "--controller", str(folder / "HinfController.fmu"), "--u-g-m-s", "0.2",
                               "--t-g-s", "1", "--t-end", "2", "-o", str(out), "--quiet", "--json"])
        summary = json.loads(capsys.readouterr().out)
        assert status == 0 and summary["status"] == "completed" and summary["rows"] == 201
        csvs.append((out / "cosim.csv").read_bytes())
    assert csvs[0] == csvs[1]
