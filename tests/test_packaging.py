"""Packaging: the package list of pyproject.toml, the plant FMU's runtime-only bundle, a
normal (not editable) install that builds both FMUs from the repository, and the shape of
the code: imports point down the layers and form no circle, no ``global`` statement, no
module over 600 lines."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import sysconfig
import textwrap
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

from flexase.fmi.build import PLANT_RUNTIME, stage_plant_runtime

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src" / "flexase"


def test_pyproject_lists_every_package():
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {"flexase" + "".join(f".{p}" for p in d.relative_to(SRC).parts)
               for d in [SRC, *SRC.rglob("*")] if d.is_dir() and (d / "__init__.py").is_file()
               and "__pycache__" not in d.parts}
    assert set(config["packages"]) == on_disk | {"flexase.fmi.slaves"}
    assert config["package-dir"]["flexase.fmi.slaves"] == "fmu_src"


def test_plant_runtime_runs_on_its_own(tmp_path):
    """The staged runtime is all the plant FMU needs: a fresh process with only it on the
    path trims and steps the plant and never imports the analyses, plots or fmpy."""
    package = stage_plant_runtime(tmp_path)
    bundled = {p.relative_to(package).parts[0] for p in package.rglob("*.py")}
    assert not bundled & {"cli", "analyses", "synthesis", "io"}
    assert not (package / "fmi").exists()
    runtime = sorted(p.name for p in (package / "runtime").glob("*.py"))
    assert runtime == ["__init__.py", "fmu_variables.py", "integrator_state.py", "plant.py"]
    script = textwrap.dedent("""
        import sys
        from flexase.runtime.plant import AircraftPlant
        plant = AircraftPlant(sys.argv[1], n_modes=8)
        plant.initialize(start_at_trim=True)
        assert plant.do_step(0.0, 0.01), plant.message
        import flexase
        outside = [m for m, mod in sys.modules.items() if m.startswith("flexase")
                   and not str(getattr(mod, "__file__", None) or sys.argv[2]).startswith(sys.argv[2])]
        heavy = [m for m in ("matplotlib", "fmpy", "pythonfmu", "control") if m in sys.modules]
        print(flexase.__file__, outside, heavy)
    """)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", script, str(REPO / "models" / "flying_wing.toml"), str(tmp_path)],
                         capture_output=True, text=True, env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [str(package / "__init__.py"), "[]", "[]"]


def test_plant_fmu_bundles_the_runtime_only(tmp_path):
    from flexase.fmi.build import build_plant_fmu

    fmu = build_plant_fmu(REPO / "models" / "goland.toml", tmp_path)
    names = zipfile.ZipFile(fmu).namelist()
    bundled = sorted({n.split("/")[2] for n in names if n.startswith("resources/flexase/") and n.count("/") > 2})
    assert bundled == sorted({entry.split("/")[0] for entry in PLANT_RUNTIME if "/" in entry or "." not in entry})
    assert "resources/flexase/fmi/build.py" not in names and "resources/flexase/cli/main.py" not in names


def test_a_normal_install_builds_both_fmus(tmp_path):
    """``pip install .`` (a wheel, not editable) into a fresh environment, then
    ``python build_fmu.py --out dist`` from the repository."""
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(REPO), "-w", str(wheels)],
                   check=True, capture_output=True)
    env_dir = tmp_path / "env"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    site = Path(subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # numpy, scipy, ... from this environment: a plain path entry (its .pth files, such as an
    # editable flexase's finder, are not processed).
    (site / "test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    wheel = next(wheels.glob("flexase-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
                    "--no-index", str(wheel)], check=True, capture_output=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "FLEXASE_FMU_SRC")}
    where = subprocess.run([python, "-c", "import flexase; print(flexase.__file__)"], capture_output=True, text=True,
                           env=env, cwd=tmp_path, check=True).stdout.strip()
    assert Path(where).is_relative_to(site)
    dist = tmp_path / "dist"
    build = subprocess.run([python, "build_fmu.py", "--out", str(dist)], capture_output=True, text=True, env=env,
                           cwd=REPO)
    assert build.returncode == 0, build.stderr[-2000:]
    for name in ("FlexibleAircraft.fmu", "HinfController.fmu", "ClosedLoop.ssp"):
        assert (dist / name).stat().st_size > 0


@pytest.mark.parametrize("missing", ["fmu_src"])
def test_fmu_src_dir_names_what_is_missing(monkeypatch, tmp_path, missing):
    from flexase.fmi.build import fmu_src_dir

    monkeypatch.setenv("FLEXASE_FMU_SRC", str(tmp_path / missing))
    with pytest.raises(FileNotFoundError, match="FLEXASE_FMU_SRC"):
        fmu_src_dir()


LAYERS = {"errors": 0, "settings": 0, "params": 0, "limits": 0, "threads": 0, "model": 1, "structure": 2, "modal": 3,
          "aero": 3, "dynamics": 4, "solvers": 5, "synthesis": 6, "io": 6, "runtime": 6, "fmi": 7, "analyses": 8,
          "reproduce": 9, "cli": 9, "__main__": 9}
"""The pipeline, bottom up: a module may import flexase modules of its own layer or below."""

MAX_LINES = 600
"""Most lines of one module."""



def module_name(path: Path) -> str:
    """``flexase.a.b`` of ``src/flexase/a/b.py`` (``flexase.a`` of ``a/__init__.py``)."""
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(("flexase", *(parts[:-1] if parts[-1] == "__init__" else parts)))


MODULES = {module_name(p): p for p in sorted(SRC.rglob("*.py")) if "__pycache__" not in p.parts}


def flexase_imports(path: Path) -> list[str]:
    """The flexase modules ``path`` imports, at module level or inside functions
    (``from flexase.x import y`` counts as ``flexase.x.y`` when that is a module, else
    ``flexase.x``)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name == "flexase" or a.name.startswith("flexase.")]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and (node.module == "flexase" or node.module.startswith("flexase.")):
            out += [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES else node.module
                    for a in node.names]
    return out


def test_dependencies_point_one_way():
    problems = []
    for name, path in MODULES.items():
        parts = name.split(".")[1:]
        if not parts:
            continue  # the API table names modules as strings and imports them on first use
        assert parts[0] in LAYERS, f"{name}: add its room to LAYERS"
        here = LAYERS[parts[0]]
        for there in flexase_imports(path):
            top = there.split(".")[1] if there != "flexase" else None
            if top is not None and LAYERS.get(top, -1) > here:
                problems.append(f"{name} imports {there}")
    assert not problems, problems


def import_circles(graph: dict[str, list[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module, or of one that imports
    itself (Tarjan), each sorted."""
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph.get(v, ()):
                circles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return circles


def test_the_circle_finder_finds_circles():
    assert import_circles({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c"]]
    assert import_circles({"a": ["a"], "b": []}) == [["a"]]
    assert import_circles({"a": ["b"], "b": []}) == []


def test_no_import_circle():
    """No circle of imports between flexase modules, at module level or inside functions
    (a lazy import does not excuse a circle).  A package's ``__init__`` re-exporting its
    modules is not one: importing ``pkg.mod`` runs ``pkg/__init__`` first, but that is
    not an edge here."""
    graph = {name: [m for m in flexase_imports(path) if m in MODULES] for name, path in MODULES.items()}
    assert sum(map(len, graph.values())) > 100  # the scan sees the imports
    assert import_circles(graph) == []


def _sources():
    return [p for root in (SRC, REPO / "fmu_src") for p in sorted(root.rglob("*.py")) if "__pycache__" not in p.parts]


def test_no_global_statement():
    found = [f"{p.relative_to(REPO)}:{node.lineno}" for p in _sources()
             for node in ast.walk(ast.parse(p.read_text())) if isinstance(node, ast.Global)]
    assert found == []


def test_no_module_over_600_lines():
    long = {}
    for path in _sources():
        lines = len(path.read_text().splitlines())
        where = path.relative_to(SRC).as_posix() if path.is_relative_to(SRC) else path.relative_to(REPO).as_posix()
        if lines > MAX_LINES:
            long[where] = lines
    assert long == {}
