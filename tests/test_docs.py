"""The docs site builds with warnings as errors, and every public API name has an
Examples section whose doctest passes (run from the repository's root, as a reader
of the examples would)."""

from __future__ import annotations

import doctest
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import flexase

REPO = Path(__file__).resolve().parents[1]
ERRORS = {"FlexaseError", "InputError", "ModelError", "SolverError", "TrimFailed"}
PUBLIC = sorted(set(flexase._API) - ERRORS)
"""The API table of :mod:`flexase` without the error classes."""
MORE = ["flexase.reproduce.rows.verdict"]
"""Other documented functions whose examples run."""


def _object(name: str):
    if "." not in name:
        return getattr(flexase, name)
    module, attr = name.rsplit(".", 1)
    return getattr(importlib.import_module(module), attr)


@pytest.mark.parametrize("name", PUBLIC + MORE)
def test_examples_run(name, monkeypatch):
    obj = _object(name)
    assert "Examples\n" in (obj.__doc__ or ""), f"{name}: no Examples section"
    monkeypatch.chdir(REPO)
    finder = doctest.DocTestFinder(recurse=False)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in finder.find(obj, name, globs={}) if t.examples]
    assert tests, f"{name}: no doctest examples"
    for test in tests:
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"


def test_every_public_name_is_in_the_api_reference():
    text = (REPO / "docs" / "api.rst").read_text()
    for name in PUBLIC:
        assert f"flexase.{name}" in text, name


def test_sphinx_build_warnings_are_errors(tmp_path):
    """``sphinx-build -W`` of docs/ (the user guide, FMU guide, API reference, benchmark
    and reproduction pages, changelog)."""
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                          "-d", str(tmp_path / "doctrees"), str(REPO / "docs"), str(tmp_path / "html")],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-4000:]
    html = tmp_path / "html"
    for page in ("index", "api", "reproduction", "performance-data", "changelog", "model-files", "fmus"):
        assert (html / f"{page}.html").is_file(), page
    api = (html / "api.html").read_text()
    assert all(f"flexase.{name}" in api for name in PUBLIC)
    assert "Examples" in api
