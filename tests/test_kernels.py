"""The numba kernels of the right-hand side (flexase.dynamics.kernels) against
the numpy path they accelerate: right-hand sides and deformed shapes at random
states of a free and a clamped model, with and without gust, flap, thrust and
aerodynamics; whole TR-BDF2 trajectories; the plant and its FMU in a Python
without numba; the switch and the compiled-code cache.  Both paths are
cross-checked against independent references in tests/test_fast_kernels.py
(tensor path, node-by-node loops, strip theory)."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from flexase.aero.gust import GustShape, darpa_intensity
from flexase.dynamics import kinematics as kin
from flexase.dynamics.integrate import integrate
from flexase.dynamics.measurements import _node_rotation_vector, rotation_vector
from flexase.dynamics.system import AeroelasticSystem
from flexase.structure.recovery import so3_exp

pytest.importorskip("numba")


def _relative(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def _pair(structure, n, **options):
    modes = structure.intrinsic(n, symmetric_only=structure.fe.free)
    return (AeroelasticSystem(structure, modes, compiled=True, **options),
            AeroelasticSystem(structure, modes, compiled=False, **options))


def _random_state(system, seed):
    rng = np.random.default_rng(seed)
    lay = system.layout
    x = system.initial_state()
    x[lay.q1] += 0.3 * rng.normal(size=lay.n_modes)
    x[lay.q2] += 2.0 * rng.normal(size=lay.n_elastic)
    x[lay.qa] += 0.1 * rng.normal(size=lay.qa.stop - lay.qa.start)
    x[lay.quat] += 0.1 * rng.normal(size=4)  # not of unit norm: the norm gain acts
    x[lay.pos] += rng.normal(size=3)
    u = np.concatenate([0.1 * rng.normal(size=len(system.control_names)),
                        50.0 * rng.normal(size=len(system.engine_names))])
    return x, u


@pytest.mark.parametrize("n", [12, 60])
@pytest.mark.parametrize("gust", [0.0, 1.7])
def test_free_flying_rhs_matches_numpy(flying_wing, n, gust):
    compiled, reference = _pair(flying_wing, n, gust_shapes=[GustShape.cosine(), GustShape.uniform()])
    assert compiled.compiled and not reference.compiled
    x, u = _random_state(compiled, n)
    w = np.array([gust, -0.5 * gust])
    f = compiled.rhs(x, u, w)
    f_ref = reference.rhs(x, u, w)
    assert _relative(f, f_ref) <= 1e-12
    lay = compiled.layout
    for block in (lay.q1, lay.q2, lay.qa, lay.quat, lay.pos):  # no block is negligible
        assert _relative(f[block], f_ref[block]) <= 1e-11
    if gust == 0.0:
        np.testing.assert_array_equal(f, compiled.rhs(x, u))  # w = 0 and no w are the same


@pytest.mark.parametrize("aerodynamics", [True, False])
def test_clamped_rhs_matches_numpy(goland, aerodynamics):
    """The Goland wing: the freestream mode in the structure and the strips, or no air."""
    compiled, reference = _pair(goland, 10, aerodynamics=aerodynamics)
    assert compiled.freestream == aerodynamics
    x, u = _random_state(compiled, 3)
    assert _relative(compiled.rhs(x, u), reference.rhs(x, u)) <= 1e-12


def test_shapes_match_numpy(flying_wing):
    compiled, reference = _pair(flying_wing, 40)
    x, _ = _random_state(compiled, 11)
    a, b = compiled.shape(x), reference.shape(x)
    assert np.abs(b.positions - flying_wing.mesh.positions).max() > 0.1  # a large deformation
    assert _relative(a.positions, b.positions) <= 1e-12
    assert np.abs(a.rotations - b.rotations).max() <= 1e-12
    derivatives = compiled.shape(x, derivatives=True)  # the numpy path, shared
    assert _relative(derivatives.dpsi_dq2, reference.shape(x, derivatives=True).dpsi_dq2) <= 1e-12


def test_node_offsets_of_many_states_match_the_numpy_shapes(flying_wing):
    """The campaign's tip heights of a whole run (one compiled call, ``node_offsets``) against
    the numpy path's deformed shape of each state, rotated into the reference node's axes."""
    from flexase.analyses.campaign.case import tip_height, tip_heights
    from flexase.dynamics.compiled import node_offsets

    compiled, reference = _pair(flying_wing, 40)
    states = np.array([_random_state(compiled, seed)[0] for seed in range(7)])
    ref, tip = compiled.reference_node, flying_wing.mesh.n_nodes - 1
    offsets = node_offsets(compiled, states, tip, chunk=3)  # chunks of 3, 3 and 1
    assert node_offsets(reference, states, tip) is None
    for x, offset in zip(states, offsets):
        shape = reference.shape(x)
        turn = kin.matrix_from_quat(x[compiled.layout.quat])
        expected = turn.T @ (shape.positions[tip] - shape.positions[ref])
        assert np.abs(expected).max() > 1.0 and np.abs(offset - expected).max() <= 1e-12 * np.abs(expected).max()
    heights = tip_heights(compiled, states, tip)
    assert np.ptp(heights) > 0.1  # states far apart
    np.testing.assert_allclose(heights, [tip_height(reference, x, tip) for x in states], rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", ["flap", "gust"])
def test_trajectories_match_numpy(flying_wing, case):
    """1 s of TR-BDF2 from the trim through a flap pulse or a DARPA gust."""
    from flexase.solvers.trim import trim

    compiled, reference = _pair(flying_wing, 24, gust_shapes=[GustShape.cosine()])
    result = trim(compiled)
    u0 = result.inputs

    def inputs(t):
        u = u0.copy()
        if case == "flap":
            u[0] += np.radians(2.0) * 0.5 * (1.0 - np.cos(2.0 * np.pi * min(t, 1.0)))
        return np.concatenate([u, [darpa_intensity(t, 1.0, 2.0) if case == "gust" else 0.0]])

    runs = []
    for system in (compiled, reference):
        nu = system.n_inputs
        runs.append(integrate(lambda t, x, uw: system.rhs(x, uw[:nu], uw[nu:]),
                              lambda t, x, uw: system.jacobian(x, uw[:nu], uw[nu:])[0],
                              (0.0, 1.0), result.state, 0.02, inputs=inputs, condense=system.layout.qa))
    fast, slow = runs
    assert fast.success and slow.success
    assert np.abs(fast.x - result.state).max(axis=0)[compiled.layout.q2].max() > 1e-3  # the wing responds
    assert np.abs(fast.x - slow.x).max() <= 1e-10 * np.abs(slow.x).max()
    assert fast.n_newton_iters == slow.n_newton_iters


def test_scalar_rotation_helpers_match_the_vectorised_ones():
    rng = np.random.default_rng(4)
    for k in range(40):
        # large angles too: every branch of the matrix-to-quaternion conversion
        m = so3_exp(rng.normal(size=3) * (3.0 if k % 2 else 0.3))
        p_ref = rng.normal(size=4)
        expected = rotation_vector(p_ref, kin.quat_from_matrix(m))
        assert np.abs(np.array(_node_rotation_vector(p_ref.tolist(), m.tolist())) - expected).max() <= 1e-13
        p = rng.normal(size=4)
        assert np.abs(kin.matrix_from_quat(p) - kin.matrix_from_quat(p[None])[0]).max() <= 1e-15


def _python(script, env=None, timeout=600):
    import os

    run = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True,
                         timeout=timeout, env=None if env is None else {**os.environ, **env})
    assert run.returncode == 0, run.stderr[-3000:]
    return run.stdout


PLANT_RUN = """
    import json, sys
    {block}
    import numpy as np
    from flexase.params import Gust
    from flexase.runtime.plant import AircraftPlant
    plant = AircraftPlant({model!r}, n_modes=12, gust=Gust(u_g_m_s=1.0, t_g_s=0.2))
    plant.initialize(start_at_trim=True)
    plant.set_input("flap_symmetric_deg", plant.inputs["flap_symmetric_deg"] + 1.0)
    rows = []
    for k in range(20):
        assert plant.do_step(0.01 * k, 0.01), plant.message
        rows.append([plant.outputs()[n] for n in plant.output_names])
    print(json.dumps({{"compiled": plant.system.compiled, "outputs": rows}}))
"""


def test_plant_without_numba_and_with_the_switch_off(models_dir):
    """A Python where numba cannot be imported, and FLEXASE_NUMBA=0, take the numpy
    path; a plant run (trim, flap step, DARPA gust) gives the compiled path's outputs."""
    model = str(models_dir / "flying_wing.toml")
    runs = {
        "compiled": _python(PLANT_RUN.format(block="", model=model)),
        "no numba": _python(PLANT_RUN.format(block="sys.modules['numba'] = None", model=model)),
        "switch": _python(PLANT_RUN.format(block="", model=model), env={"FLEXASE_NUMBA": "0"}),
    }
    results = {k: json.loads(v.strip().splitlines()[-1]) for k, v in runs.items()}
    assert [r["compiled"] for r in results.values()] == [True, False, False]
    reference = np.array(results["compiled"]["outputs"])
    assert np.abs(reference - reference[0]).max() > 1e-3  # the aircraft moves
    for key in ("no numba", "switch"):
        other = np.array(results[key]["outputs"])
        assert np.abs(other - reference).max() <= 1e-10 * np.abs(reference).max(), key


def test_compiled_code_is_cached_by_content(tmp_path):
    """The first process compiles into the cache folder (a copy of the kernel sources
    named by their digest, numba's own in-tree cache next to it); a copy of the whole
    package elsewhere (as an FMU unpacks it) finds the same folder and loads from it."""
    import shutil

    import flexase

    cache = tmp_path / "cache"
    copy = tmp_path / "copy"
    shutil.copytree(Path(flexase.__file__).parent, copy / "flexase", ignore=shutil.ignore_patterns("__pycache__"))
    script = """
        import sys
        sys.path.insert(0, {folder!r})  # '': the installed package
        import numpy as np
        import flexase
        from flexase.dynamics import kernel_cache
        loaded = kernel_cache.load()
        shape = loaded.rhs.shape_kernel
        q2 = np.ones(1); phi2 = np.zeros((1, 12))
        args = (q2, phi2, np.tile(np.eye(6), (1, 1, 1)), np.ones(1), np.array([1]), np.array([0]),
                np.array([0]), np.array([False]), np.tile(np.eye(3), (1, 1, 1)), np.tile(np.eye(3), (1, 1, 1)),
                np.zeros((1, 3)), 0, np.array([1.0, 0, 0, 0]), np.zeros(3), np.empty((1, 2, 6)),
                np.empty((1, 2, 6)), np.empty((2, 3)), np.empty((2, 3, 3)))
        shape(*args)
        print(flexase.__file__, loaded.folder, loaded.rhs.__file__, sum(shape.stats.cache_hits.values()),
              sum(shape.stats.cache_misses.values()))
    """
    env = {"FLEXASE_NUMBA_CACHE": str(cache)}
    first = _python(script.format(folder=""), env=env).split()
    second = _python(script.format(folder=str(copy)), env=env).split()
    assert first[0] != second[0] and second[0].startswith(str(copy))  # two copies of the package
    assert first[1] == second[1] and first[1].startswith(str(cache))  # one folder of compiled code
    assert first[2] == second[2] and first[2].startswith(first[1])  # the kernels imported from it
    assert list(cache.rglob("*.nbi"))
    assert (int(first[3]), int(first[4])) == (0, 1)  # compiled
    assert (int(second[3]), int(second[4])) == (1, 0)  # loaded, not compiled


def test_the_cache_key_follows_the_kernel_sources_and_their_arrays(tmp_path, monkeypatch):
    """The cache folder is named by the text of the kernel sources and of the definition
    of the arrays they are given: a change of either is a new folder."""
    from flexase.dynamics import kernel_cache

    assert set(kernel_cache.SOURCES) < set(kernel_cache.KEYED) and "kernel_arrays.py" in kernel_cache.KEYED
    here = Path(kernel_cache.__file__).parent
    key = kernel_cache.cache_key()
    assert kernel_cache.cache_key(here) == key
    for name in ("step_kernel.py", "kernel_arrays.py", "trbdf2.py"):
        fake = tmp_path / name.replace(".py", "")
        fake.mkdir()
        for other in kernel_cache.KEYED:
            text = (here / other).read_text()
            (fake / other).write_text(text + "\n# changed\n" if other == name else text)
        assert kernel_cache.cache_key(fake) != key, name
    monkeypatch.setenv("FLEXASE_NUMBA_CACHE", str(tmp_path / "base"))
    assert kernel_cache.cache_folder() == tmp_path / "base" / key / kernel_cache.PACKAGE


def test_an_unwritable_cache_folder_falls_back_to_the_package_files(tmp_path):
    """FLEXASE_NUMBA_CACHE that cannot be made a folder: the kernels are imported from the
    package's own files (numba caching next to them), still compiled; the package's
    module itself holds plain functions."""
    blocker = tmp_path / "a file"
    blocker.write_text("")
    script = """
        import flexase.dynamics.kernels as package
        from flexase.dynamics import kernel_cache
        loaded = kernel_cache.load()
        from pathlib import Path
        print(loaded.folder == Path(package.__file__).resolve().parent, loaded.rhs.available(),
              loaded.rhs.__name__ != package.__name__, package.available(),
              type(loaded.rhs.rhs_kernel).__name__, type(package.rhs_kernel).__name__)
    """
    out = _python(script, env={"FLEXASE_NUMBA_CACHE": str(blocker / "cache")}).split()
    assert out[:4] == ["True", "True", "True", "False"]
    assert out[4] == "CPUDispatcher" and out[5] == "function"



@pytest.mark.parametrize("n", [12, 60])
def test_compiled_gust_shapes_match_numpy(flying_wing, n):
    """Every spanwise shape the kernels evaluate (off-centre, so that the 1-cos one is cut off
    on one wing), the kernel's gust modal velocity against gust_matrix @ w, and a shape of
    any other field, which keeps the numpy gust field (KernelArrays.gust_compiled False)."""
    from flexase.dynamics.compiled import gust_amplitudes

    shapes = [GustShape.cosine(y0=5.0, L_y=60.0), GustShape.one_minus_cos(y0=-10.0, L_y=40.0), GustShape.uniform()]
    compiled, reference = _pair(flying_wing, n, gust_shapes=shapes)
    assert compiled.kernel_arrays.gust_compiled
    x, u = _random_state(compiled, 7 + n)
    w = np.array([1.3, -0.8, 0.4])
    assert _relative(compiled.rhs(x, u, w), reference.rhs(x, u, w)) < 1e-12
    shape = reference.shape(x)
    q1g = reference.gust_matrix(shape, x[reference.layout.quat])[0] @ w
    assert _relative(gust_amplitudes(compiled, x, w), q1g) < 1e-12
    custom = [GustShape("ramp", lambda r: np.stack([0 * r[:, 0], 0 * r[:, 0], 0.01 * r[:, 1]], axis=1))]
    other, other_reference = _pair(flying_wing, n, gust_shapes=custom)
    assert not other.kernel_arrays.gust_compiled and gust_amplitudes(other, x, w[:1]) is None
    assert _relative(other.rhs(x, u, w[:1]), other_reference.rhs(x, u, w[:1])) < 1e-12
