"""Hostile model files and command lines (issue 11, "Model files and the CLI"): each case
once crashed, hung, ran unbounded or printed invalid JSON; each now ends with one line
naming the file, the table or the option and the reason, exit status 2, before anything
large is allocated or computed."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexase import limits
from flexase.cli import main
from flexase.errors import ModelError, ResourceError
from flexase.model import load_model
from flexase.structure import build_structure

MODELS = Path(__file__).resolve().parents[1] / "models"


def run(capsys, *argv):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def edited(tmp_path, name: str, old: str, new: str, source: str = "goland.toml") -> Path:
    text = (MODELS / source).read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def refuse(capsys, *argv, match: str) -> str:
    """The command exits 2 with one error line on stderr matching ``match`` (after progress
    notes, if any), nothing on stdout."""
    status, out, err = run(capsys, *argv)
    assert status == 2, (out, err)
    lines = err.strip().splitlines()
    assert out == "" and "Traceback" not in err and all(line.startswith("flexase: ") for line in lines)
    assert lines[-1].startswith("flexase: error: ") and re.search(match, lines[-1]), err
    return lines[-1]


# -- model files --------------------------------------------------------------------------
def test_deeply_nested_arrays_are_a_model_error(tmp_path, capsys):
    """20000 nested arrays: tomllib recursed until RecursionError (a traceback)."""
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 20000 + "]" * 20000 + "\n")
    refuse(capsys, "modes", path, match=f"{re.escape(str(path))}: arrays or tables nested too deeply")


def test_a_fifo_or_a_device_is_refused_without_reading(tmp_path, capsys):
    """A FIFO hung the loader (open blocks until a writer comes); /dev/zero never ends."""
    fifo = tmp_path / "model.toml"
    os.mkfifo(fifo)
    start = time.monotonic()
    refuse(capsys, "modes", fifo, match="not a regular file")
    assert time.monotonic() - start < 5.0  # no blocking open
    refuse(capsys, "modes", "/dev/zero", match="/dev/zero: is not a regular file")
    refuse(capsys, "modes", tmp_path, match="is a folder")



def test_a_fifo_as_a_spec_or_design_file_is_refused(tmp_path, capsys):
    """The campaign spec and the design file go through the model file's reader: a FIFO is
    refused at once instead of blocking the open."""
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)
    start = time.monotonic()
    refuse(capsys, "campaign", fifo, match=f"{re.escape(str(fifo))}: is not a regular file")
    refuse(capsys, "design", str(MODELS / "flying_wing.toml"), "--spec", fifo,
           match=f"{re.escape(str(fifo))}: is not a regular file")
    assert time.monotonic() - start < 5.0

def test_a_file_beyond_the_size_limit_is_refused(tmp_path, capsys, monkeypatch):
    path = tmp_path / "big.toml"
    path.write_text((MODELS / "goland.toml").read_text() + "#" * (2 * 2 ** 20))
    monkeypatch.setenv("FLEXASE_MAX_FILE_MB", "1")
    refuse(capsys, "modes", path, match=r"larger than the limit of 1 MiB \(FLEXASE_MAX_FILE_MB\)")
    monkeypatch.delenv("FLEXASE_MAX_FILE_MB")
    assert load_model(path).name == "goland"  # 2 MiB are within the default 4 MiB


@pytest.mark.parametrize("elements", [4000, 100_000_000])
def test_too_many_nodes_are_refused_before_meshing(tmp_path, capsys, elements):
    """4000 elements took 45 s and 9.7 GB before a MemoryError; 1e8 alike."""
    path = edited(tmp_path, "fine.toml", "elements = 40", f"elements = {elements}")
    start = time.process_time()
    err = refuse(capsys, "modes", path, match=r"beam\[0\]\.segment\[0\]\.elements: the model has "
                                             r"[\d,]+ nodes or more, beyond the limit of 1,000 nodes")
    assert time.process_time() - start < 2.0 and "FLEXASE_MAX_NODES" in err


def test_the_memory_estimate_refuses_a_structure_before_it_is_assembled(monkeypatch):
    """The dense eigen-solution of the flying wing's 744 dof: 80 x 744^2 = 44 MB."""
    model = load_model(MODELS / "flying_wing.toml")
    assert limits.structure_bytes(124) == pytest.approx(80 * 744 ** 2)
    monkeypatch.setenv("FLEXASE_MEMORY_LIMIT_MB", "20")
    with pytest.raises(ResourceError, match=r"flying_wing.toml: the normal modes of 124 nodes \(744 dof\): "
                                            r"needs about 44.3 MB of memory, beyond the limit of 21 MB"):
        build_structure(model)
    monkeypatch.setenv("FLEXASE_MEMORY_LIMIT_MB", "-1")
    with pytest.raises(ResourceError, match="FLEXASE_MEMORY_LIMIT_MB = '-1': must be a positive number"):
        build_structure(model)


def test_the_default_memory_limit_is_half_the_machine():
    assert limits.MEMORY.value() == limits.machine_memory_bytes() / 2 > 0


@pytest.mark.parametrize("old, new, where", [
    ("mass_per_length = 35.71", "mass_per_length = 1e-300", "section.goland.mass_per_length"),
    ("length = 6.096 ", "length = 1e-300 ", r"beam\[0\]\.segment\[0\]\.length"),
    ("EA = 1.0e10 ", "EA = 5e-324 ", "section.goland.EA"),
    ("GJ = 0.99e6 ", "GJ = 1e300 ", "section.goland.GJ"),
])
def test_near_degenerate_numbers_are_named(tmp_path, capsys, old, new, where):
    """mass_per_length 1e-300 gave exit 0 and NaN frequencies; length 1e-300 and EA 5e-324
    gave exit 2 with "Singular matrix" and no file or table."""
    path = edited(tmp_path, "tiny.toml", old, new)
    refuse(capsys, "modes", path, "--json",
           match=f"{re.escape(str(path))}: {where}: .* is outside the range of magnitudes")


def test_the_magnitude_window_keeps_every_shipped_model_and_a_tiny_but_sane_section(tmp_path, capsys):
    for name in ("goland.toml", "flying_wing.toml", "elastica.toml"):
        load_model(MODELS / name)
    path = edited(tmp_path, "light.toml", "mass_per_length = 35.71", "mass_per_length = 1e-3")
    status, out, _ = run(capsys, "modes", path, "--n-modes", "4", "--json")
    data = json.loads(out)
    assert status == 0 and all(math.isfinite(w) and w > 0 for w in data["frequencies_rad_s"])


def test_a_free_model_without_rotary_inertia_names_the_section(tmp_path, capsys):
    """The mass matrix is singular at a rotation: the message named only "free dof 3"."""
    path = edited(tmp_path, "massless.toml", "inertia_per_length = [4.15, 0.69, 3.46]",
                  "inertia_per_length = [0.0, 0.0, 0.0]", source="flying_wing.toml")
    refuse(capsys, "modes", path, match=f"{re.escape(str(path))}: section.wing.inertia_per_length: mass matrix "
                                        "singular at free dof")


def test_a_numerically_singular_stiffness_names_the_sections(tmp_path, capsys):
    """EA 1e30 beside GJ 1e-30: the structure looked like a mechanism, with no file named."""
    text = (MODELS / "goland.toml").read_text().replace("EA = 1.0e10 ", "EA = 1e30 ").replace(
        "GJ = 0.99e6 ", "GJ = 1e-30 ")
    path = tmp_path / "stiff.toml"
    path.write_text(text)
    refuse(capsys, "modes", path, match=f"{re.escape(str(path))}: section.goland: the structure is numerically "
                                        "singular")


def test_trim_at_zero_airspeed_names_the_key(tmp_path, capsys):
    path = edited(tmp_path, "still.toml", "airspeed_m_s = 12.2 ", "airspeed_m_s = 0.0 ", source="flying_wing.toml")
    refuse(capsys, "trim", path, "--n-modes", "8",
           match=f"{re.escape(str(path))}: flight.airspeed_m_s: aerodynamics needs a positive airspeed")


def test_a_model_error_without_a_table_path_has_no_empty_field():
    assert str(ModelError("m.toml", "", "why")) == "m.toml: why"
    assert str(ModelError("m.toml", "a.b", "why")) == "m.toml: a.b: why"


# -- requests beyond the limits --------------------------------------------------------------
def test_sweeps_beyond_the_point_limit_are_refused_at_once(capsys):
    """flutter --points 1e8 ran unbounded."""
    start = time.process_time()
    refuse(capsys, "flutter", MODELS / "goland.toml", "--points", "100000000",
           match=r"a flutter sweep: 100,000,000 points is beyond the limit of 1,000 points \(FLEXASE_MAX_POINTS\)")
    refuse(capsys, "figures", MODELS / "flying_wing.toml", "--points", "5000", match="a payload sweep: 5,000 points")
    assert time.process_time() - start < 1.0


def test_runs_beyond_the_step_limit_are_refused_before_the_trim(capsys, tmp_path):
    """response --t-end 1e9 ran unbounded; cosim --t-end 1e9 --step 1e-6 raised ArrayMemoryError."""
    start = time.process_time()
    refuse(capsys, "response", MODELS / "flying_wing.toml", "--t-end", "1e9", "--out", tmp_path / "r",
           match=r"a response of t_end = 1e\+09 s at step = 0.02 s: 50,000,000,000 steps is beyond the limit "
                 r"of 1,000,000 steps \(FLEXASE_MAX_STEPS\); lengthen --step or shorten --t-end")
    for name in ("contributions", "gust-response"):
        refuse(capsys, name, MODELS / "flying_wing.toml", "--t-end", "1e7", "--out", tmp_path / name,
               match="a closed-loop run of t_end = 1e\\+07 s")
    assert time.process_time() - start < 1.0
    assert limits.run_steps(math.inf, 0.01) == math.inf and limits.run_steps(1.0, 0.3) == 4


def test_a_run_whose_history_does_not_fit_is_refused(monkeypatch):
    monkeypatch.setenv("FLEXASE_MEMORY_LIMIT_MB", "1")
    with pytest.raises(ResourceError, match=r"needs about 9.5 MB of memory"):
        limits.check_run(100.0, 0.01, 100)  # 10001 rows of 100 floats and their overhead: 950 bytes
    monkeypatch.setenv("FLEXASE_MAX_STEPS", "10")
    with pytest.raises(ResourceError, match=r"10,000 steps is beyond the limit of 10 steps"):
        limits.check_run(100.0, 0.01)


# -- output paths, checked before any computation --------------------------------------------
def _no_compute(monkeypatch):
    import flexase.structure as structure

    def refuse_to_build(*args, **kwargs):
        raise AssertionError("computed before the output path was checked")

    for module in ("flexase.analyses.flight", "flexase.analyses.flutter", "flexase.analyses.structural"):
        monkeypatch.setattr(f"{module}.build_structure", refuse_to_build)
    monkeypatch.setattr(structure, "build_structure", refuse_to_build)


@pytest.mark.parametrize("target, match", [
    ("{file}", "{file} is a file, not a folder"),
    ("{file}/sub", "{file} is a file, not a folder"),
    ("/proc/flexase", "cannot create the folder"),
])
def test_an_unwritable_out_folder_is_refused_before_any_compute(tmp_path, capsys, monkeypatch, target, match):
    """A file, a path below a file, an unwritable place: the response ran 30 s, then a traceback."""
    afile = tmp_path / "afile"
    afile.write_text("x")
    _no_compute(monkeypatch)
    target, match = target.format(file=afile), match.format(file=afile)
    refuse(capsys, "response", MODELS / "flying_wing.toml", "--out", target,
           match=f"--out {re.escape(target)}: {re.escape(match)}")


def test_an_unwritable_plot_file_is_refused_before_any_compute(tmp_path, capsys, monkeypatch):
    afile = tmp_path / "afile"
    afile.write_text("x")
    _no_compute(monkeypatch)
    refuse(capsys, "flutter", MODELS / "goland.toml", "--plot", "/proc/x.png",
           match="--plot /proc/x.png: cannot write into the folder")
    refuse(capsys, "flutter", MODELS / "goland.toml", "--plot", afile / "x.png", match="is a file, not a folder")
    refuse(capsys, "flutter", MODELS / "goland.toml", "--plot", tmp_path, match="is a folder; give a file name")


def test_a_refused_command_removes_the_folders_it_created(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[model]\n")
    refuse(capsys, "response", bad, "--out", tmp_path / "new" / "deeper", match="bad.toml")
    assert not (tmp_path / "new").exists()


# -- strict JSON ---------------------------------------------------------------------------
def test_json_output_is_strict(capsys):
    """Every --json output parses with a parser that rejects NaN and Infinity."""
    status, out, _ = run(capsys, "modes", MODELS / "goland.toml", "--n-modes", "5", "--json")

    def strict(constant):
        raise ValueError(f"non-standard JSON constant {constant}")

    assert status == 0 and json.loads(out, parse_constant=strict)["n_modes"] == 5


def test_ctrl_c_while_the_modules_load_is_exit_130():
    """A SIGINT before main() starts (imports are slow on a loaded machine) left a traceback."""
    code = ("import builtins, sys\n"
            "real = builtins.__import__\n"
            "def hit(name, *a, **k):\n"
            "    if name == 'flexase.cli.main':\n"
            "        raise KeyboardInterrupt\n"
            "    return real(name, *a, **k)\n"
            "builtins.__import__ = hit\n"
            "from flexase.__main__ import main\n"
            "sys.exit(main(['modes', 'x']))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130 and "Traceback" not in proc.stderr and "interrupted" in proc.stderr
