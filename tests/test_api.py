"""The Python API: lazy top-level names, result objects whose fields are the CLI's JSON
keys (the CLI prints exactly ``to_dict()``), figures returned, one error hierarchy."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import flexase
from flexase.cli import main
from flexase.errors import DesignFailed, FlexaseError, InputError, ModelError, SolverError, TrimFailed

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO / "models"


def cli_json(capsys, *argv) -> tuple[int, dict]:
    code = main([*map(str, argv), "--json"])
    return code, json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_every_api_name_resolves_and_is_listed():
    for name in ("load_model", "modes", "static", "flutter", "trim", "stability", "linearise", "simulate",
                 "design_hinf", "AircraftPlant", "cosimulate"):
        assert name in flexase.__all__ and callable(getattr(flexase, name))
    with pytest.raises(AttributeError):
        flexase.no_such_thing  # noqa: B018


def test_importing_flexase_pulls_in_no_analysis_stack():
    code = ("import sys, flexase; flexase.load_model(sys.argv[1]); "
            "print(sorted(m for m in ('matplotlib', 'fmpy', 'pythonfmu', 'control', 'flexase.analyses') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, str(MODELS / "goland.toml")], capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "[]"


def test_cli_prints_the_report_of_the_api(capsys):
    code, printed = cli_json(capsys, "modes", MODELS / "goland.toml", "--n-modes", "5")
    report = flexase.modes(MODELS / "goland.toml", n_modes=5)
    assert code == 0 and printed == report.to_dict()
    assert report.frequencies_hz[0] == pytest.approx(7.66, abs=0.01)  # Goland first bending
    code, printed = cli_json(capsys, "trim", MODELS / "flying_wing.toml", "--rigid", "--payload-kg", "0")
    report = flexase.trim(MODELS / "flying_wing.toml", rigid=True, payload_kg=0.0)
    assert code == 0 and printed == report.to_dict()
    assert set(printed) == {"model", "converged", "message", "n_modes", "payload_kg", "alpha_deg", "pitch_deg",
                            "thrust_N", "thrust_per_engine_N", "flap_deg", "tip_deflection_m", "iterations"}
    assert report.result.state.shape == (report.system.layout.size,)  # the details stay available


def test_linearise_and_stability_agree():
    model = flexase.load_model(MODELS / "flying_wing.toml")
    lin = flexase.linearise(model, rigid=True, payload_kg=227.0)
    st = flexase.stability(model, rigid=True, payload_kg=227.0)
    lam = np.linalg.eigvals(lin.linear.a)
    assert np.min(np.abs(lam - complex(st.phugoid["real"], st.phugoid["imag"]))) < 1e-8
    assert lin.statespace().nstates == len(lin.state_names)
    assert json.loads(json.dumps(st.to_dict()))["trim"]["n_modes"] == 6


def test_reports_are_valid_json_without_nan():
    from flexase.analyses.report import Report, jsonable

    assert jsonable({"a": np.float64("nan"), "b": [np.inf, 1.5], "c": np.array([1 + 2j])}) == \
        {"a": None, "b": [None, 1.5], "c": [[1.0, 2.0]]}
    from flexase.analyses.structural import ModesReport

    assert issubclass(ModesReport, Report)


def test_plots_return_the_figure_and_write_only_when_asked(tmp_path):
    from matplotlib.figure import Figure

    from flexase.io import plots

    fig = plots.plot_hankel([3.0, 2.0, 1.0], title="t")
    assert isinstance(fig, Figure) and not list(tmp_path.iterdir())
    plots.plot_hankel([3.0, 2.0, 1.0], path=tmp_path / "h.png")
    assert (tmp_path / "h.png").read_bytes()[:4] == b"\x89PNG"


def test_one_error_hierarchy_and_the_cli_exit_codes(capsys, monkeypatch, tmp_path):
    assert issubclass(ModelError, InputError) and issubclass(TrimFailed, SolverError)
    assert issubclass(InputError, FlexaseError) and issubclass(SolverError, FlexaseError)
    with pytest.raises(ModelError):
        flexase.load_model(tmp_path / "missing.toml")
    assert main(["design", str(MODELS / "goland.toml")]) == 2  # bad input: a clamped model
    assert "free-flying" in capsys.readouterr().err

    def unstabilising(*args, **kwargs):
        raise DesignFailed("design: the controller does not stabilise the full-order model")

    from flexase.cli import control

    monkeypatch.setattr(control, "design_hinf", unstabilising)
    assert main(["design", str(MODELS / "flying_wing.toml")]) == 1  # a solver failure, not bad input
    assert "does not stabilise" in capsys.readouterr().err
