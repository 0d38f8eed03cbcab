"""flexase.settings is the one reader of the FLEXASE_* variables: no other module of the
package reads one, the FMU slaves read only those marked ``fmu=True``, every variable
mentioned anywhere is listed, and the README holds the table of them."""

from __future__ import annotations

import ast
import os
import re
from pathlib import Path

import pytest

from flexase import settings

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src" / "flexase"
NAMES = {v.name for v in settings.VARIABLES}
FMU_NAMES = {v.name for v in settings.VARIABLES if v.fmu}
MENTION = re.compile(r"\bFLEXASE_[A-Z0-9_]*[A-Z0-9]")


WHOLE = "<the whole environment>"
UNKNOWN = "<a name not known from the source>"


def _is_environ(node: ast.AST) -> bool:
    return ((isinstance(node, ast.Attribute) and node.attr == "environ"
             and isinstance(node.value, ast.Name) and node.value.id == "os")
            or (isinstance(node, ast.Name) and node.id == "environ"))


def _is_getenv(node: ast.AST) -> bool:
    return ((isinstance(node, ast.Attribute) and node.attr == "getenv"
             and isinstance(node.value, ast.Name) and node.value.id == "os")
            or (isinstance(node, ast.Name) and node.id == "getenv"))


def environment_reads(source: str) -> list[str]:
    """The names of the environment variables a module's source reads (``os.environ[K]``,
    ``os.environ.get(K)`` and the other methods of one key, ``K in os.environ``,
    ``os.getenv(K)``), ``K`` a string or a module-level string constant; a key of another
    form is :data:`UNKNOWN`, any other use of ``os.environ`` (a copy, ``**os.environ``)
    :data:`WHOLE`."""
    tree = ast.parse(source)
    constants = {t.id: n.value.value for n in tree.body if isinstance(n, ast.Assign)
                 and isinstance(n.value, ast.Constant) and isinstance(n.value.value, str)
                 for t in n.targets if isinstance(t, ast.Name)}
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}

    def key(node):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            return node.value
        if isinstance(node, ast.Name) and node.id in constants:
            return constants[node.id]
        return UNKNOWN

    reads = []
    for node in ast.walk(tree):
        parent = parents.get(node)
        if _is_getenv(node) and isinstance(parent, ast.Call) and parent.func is node:
            reads.append(key(parent.args[0]) if parent.args else UNKNOWN)
        elif _is_environ(node):
            if isinstance(parent, ast.Subscript) and parent.value is node:
                reads.append(key(parent.slice))
            elif (isinstance(parent, ast.Attribute) and parent.attr in ("get", "pop", "setdefault")
                  and isinstance(parents.get(parent), ast.Call) and parents[parent].args):
                reads.append(key(parents[parent].args[0]))
            elif isinstance(parent, ast.Compare) and parent.comparators[-1] is node:
                reads.append(key(parent.left))
            else:
                reads.append(WHOLE)
    return reads


def test_the_reader_finds_every_form_of_read():
    source = ("import os\nfrom os import environ, getenv\nK = 'FLEXASE_A'\n"
              "os.environ.get(K)\nos.environ['FLEXASE_B']\n'FLEXASE_C' in os.environ\ngetenv('FLEXASE_D')\n"
              "environ.setdefault('FLEXASE_E', '1')\nos.environ.get(k)\nenv = dict(os.environ)\n")
    assert sorted(environment_reads(source)) == sorted(["FLEXASE_A", "FLEXASE_B", "FLEXASE_C", "FLEXASE_D",
                                                        "FLEXASE_E", UNKNOWN, WHOLE])


def _modules(root: Path):
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def test_only_settings_reads_flexase_variables():
    found = {}
    for path in _modules(SRC):
        where = path.relative_to(SRC).as_posix()
        if where == "settings.py":
            continue
        reads = [k for k in environment_reads(path.read_text()) if k.startswith("FLEXASE_") or k in (WHOLE, UNKNOWN)]
        if reads:
            found[where] = reads
    assert found == {}


def test_the_fmu_slaves_read_only_their_variables():
    read = {}
    for path in _modules(REPO / "fmu_src"):
        for name in environment_reads(path.read_text()):
            read.setdefault(name, []).append(path.name)
    flexase_read = {name for name in read if name.startswith("FLEXASE_")}
    assert UNKNOWN not in read and WHOLE not in read, read
    # exactly the ones marked fmu=True: a slave reading another, or a mark on a variable
    # no slave reads, fails
    assert flexase_read == FMU_NAMES


def test_every_variable_mentioned_is_listed():
    files = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), *_modules(REPO / "src"),
             *_modules(REPO / "fmu_src"), *_modules(REPO / "benchmarks")]
    mentioned = {}
    for path in files:
        for name in MENTION.findall(path.read_text()):
            mentioned.setdefault(name, set()).add(path.relative_to(REPO).as_posix())
    assert set(mentioned) >= {"FLEXASE_NUMBA", "FLEXASE_FMU_PYTHON_ENV"}  # the scan sees them
    assert {n: sorted(p) for n, p in mentioned.items() if n not in NAMES} == {}


def test_the_variables_are_unique_and_named_flexase():
    names = [v.name for v in settings.VARIABLES]
    assert len(names) == len(set(names))
    assert all(MENTION.fullmatch(n) for n in names)


def test_the_readme_holds_the_table():
    readme = (REPO / "README.md").read_text()
    assert readme.count("\n## Environment variables\n") == 1
    section = readme.split("\n## Environment variables\n", 1)[1].split("\n## ", 1)[0]
    assert settings.table() in section
    assert settings.table().count("\n") == len(settings.VARIABLES) + 1


def test_raw_refuses_unknown_names_and_strips_blanks(monkeypatch):
    with pytest.raises(KeyError, match="FLEXASE_NO_SUCH"):
        settings.raw("FLEXASE_NO_SUCH")
    with pytest.raises(KeyError):
        settings.raw("HOME")
    monkeypatch.setenv("FLEXASE_MAX_NODES", " \t12 \n")
    assert settings.raw("FLEXASE_MAX_NODES") == "12"
    monkeypatch.setenv("FLEXASE_MAX_NODES", "  ")
    assert settings.raw("FLEXASE_MAX_NODES") is None
    monkeypatch.delenv("FLEXASE_MAX_NODES")
    assert settings.raw("FLEXASE_MAX_NODES") is None


@pytest.mark.parametrize("value, enabled", [(None, True), ("0", False), (" 0 ", False), ("1", True), ("", True)])
def test_numba_enabled(monkeypatch, value, enabled):
    if value is None:
        monkeypatch.delenv("FLEXASE_NUMBA", raising=False)
    else:
        monkeypatch.setenv("FLEXASE_NUMBA", value)
    assert settings.numba_enabled() is enabled


@pytest.mark.parametrize("value, threads", [(None, 5), ("3", 3), (" 2 ", 2), ("0", 0), ("many", 5), ("-1", 5)])
def test_blas_threads(monkeypatch, value, threads):
    if value is None:
        monkeypatch.delenv("FLEXASE_BLAS_THREADS", raising=False)
    else:
        monkeypatch.setenv("FLEXASE_BLAS_THREADS", value)
    assert settings.blas_threads(5) == threads


def test_numba_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("FLEXASE_NUMBA_CACHE", f" {tmp_path / 'kernels'} ")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert settings.numba_cache_dir() == str(tmp_path / "kernels")
    monkeypatch.delenv("FLEXASE_NUMBA_CACHE")
    assert settings.numba_cache_dir() == os.path.join(tmp_path / "xdg", "flexase", "numba")
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert settings.numba_cache_dir() == os.path.join(tmp_path / "home", ".cache", "flexase", "numba")


def test_fmu_src_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("FLEXASE_FMU_SRC", str(tmp_path))
    assert settings.fmu_src_dir() == str(tmp_path)
    monkeypatch.delenv("FLEXASE_FMU_SRC")
    assert settings.fmu_src_dir() is None
