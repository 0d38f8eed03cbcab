"""What the flexase FMU slaves need from the process that loads them (bundled in each FMU).

pythonfmu's FMU binary embeds CPython.  In a C/C++ host (a system simulator, the FMI
Compliance Checker) nothing else provides Python, so the flexase build links the binary
to the build's ``libpython`` (``flexase.fmi.pyhost``) and this module, imported by each
slave before anything else, does the rest at run time:

1. :func:`make_libpython_global` -- the binary is loaded by the host with
   ``RTLD_LOCAL``, so libpython's symbols are visible to the binary only, not to the
   extension modules (numpy's, the standard library's) that Python loads later.  The
   import machinery's own loader (``_imp.create_dynamic``, a ``dlopen``) is asked to open
   the already-mapped libpython once more with ``RTLD_GLOBAL | RTLD_NOLOAD``, which makes
   its symbols global without loading a second copy; that call then fails (libpython is
   no extension module), as expected.  Runs at import, before any extension module.
2. :func:`require` -- makes the packages a slave needs importable, or raises
   ``ImportError`` with a message that names what is missing, the Python that runs the
   FMU, what the FMU was built with (``resources/python_env.json``) and how to point the
   FMU at an environment (:data:`ENV_VARIABLE`, ``PYTHONPATH``, or ``PATH``).
3. :func:`register_clean_exit` -- pythonfmu 0.7 finalises its interpreter from a library
   destructor that runs after the C++ exit handlers have destroyed the object it resets
   (a use-after-free at process exit: "free(): corrupted unsorted chunks").  Registering
   the binary's exported ``finalizePythonInterpreter`` as an exit handler once the
   binary is loaded makes it run first, while that object is still alive; the binary is
   also pinned in memory (``RTLD_NODELETE``) so that the handler cannot outlive it.

Standard library only (never numpy or flexase): it must run before they are importable,
and the controller FMU must not depend on flexase.  All pythonfmu FMUs of a process share
``sys.modules``, so the first copy imported serves every FMU; every function is
idempotent and takes the FMU's own ``resources`` folder.
"""

import os
import sys

ENV_VARIABLE = "FLEXASE_FMU_PYTHON_ENV"
"""Environment variable: a Python environment (a venv, or any prefix) whose site-packages
an FMU running in a C/C++ host uses instead of the interpreter's own (ignored in a Python
host, whose environment is already set up)."""
RECORD_FILE = "python_env.json"
"""File in ``resources/`` in which the build records the Python it used (written by
``flexase.fmi.pyhost``)."""

_state = {"promoted": None, "environment": None, "exit_handlers": set()}


# --------------------------------------------------------------------------------------
# 1. libpython's symbols for extension modules
# --------------------------------------------------------------------------------------
def loaded_libpython():
    """Path of the shared libpython of this interpreter's version mapped into the
    process, or None (a statically linked Python, or not Linux)."""
    prefix = "libpython%d.%d" % sys.version_info[:2]
    try:
        maps = open("/proc/self/maps")
    except OSError:
        return None
    with maps:
        for line in maps:
            fields = line.split(None, 5)
            if len(fields) == 6:
                path = fields[5].strip()
                base = os.path.basename(path)
                if base.startswith(prefix) and ".so" in base:
                    return path
    return None


def make_libpython_global():
    """Make the mapped libpython's symbols global (see the module docstring).

    Returns
    -------
    str or None
        The library made global, or None when there is none to promote (its symbols are
        then already global: a Python executable, or a host that preloaded libpython).
    """
    if _state["promoted"] is not None:
        return _state["promoted"] or None
    path = loaded_libpython() if sys.platform.startswith("linux") else None
    _state["promoted"] = path or ""
    if not path:
        return None
    import _imp
    from importlib.machinery import ModuleSpec

    flags = sys.getdlopenflags()
    sys.setdlopenflags(os.RTLD_GLOBAL | os.RTLD_NOW | os.RTLD_NOLOAD)
    try:
        _imp.create_dynamic(ModuleSpec("_flexase_libpython_global", None, origin=path))
    except ImportError:
        pass  # expected: libpython defines no module; the dlopen has done its work
    finally:
        sys.setdlopenflags(flags)
    return path


make_libpython_global()


# --------------------------------------------------------------------------------------
# 2. the Python environment
# --------------------------------------------------------------------------------------
def read_record(resources):
    """The build record ``resources/python_env.json`` as a dict ({} if absent/unreadable)."""
    import json

    try:
        with open(os.path.join(str(resources), RECORD_FILE), encoding="utf-8") as fh:
            record = json.load(fh)
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def _version_tag():
    return "%d.%d" % sys.version_info[:2]


def embedded():
    """True when the FMU binary started this interpreter (a C/C++ host), False in a Python
    host such as fmpy (whose command line ``sys.orig_argv`` records)."""
    return not getattr(sys, "orig_argv", None)


def environment_site_dirs(env):
    """site-packages folders of the environment ``env`` for this Python version."""
    tag = _version_tag()
    candidates = [os.path.join(env, "lib", "python" + tag, "site-packages"),
                  os.path.join(env, "lib64", "python" + tag, "site-packages")]
    return [d for d in candidates if os.path.isdir(d)]


def _includes_system_site_packages(env):
    try:
        with open(os.path.join(env, "pyvenv.cfg"), encoding="utf-8") as fh:
            for line in fh:
                key, _, value = line.partition("=")
                if key.strip() == "include-system-site-packages":
                    return value.strip().lower() == "true"
    except OSError:
        pass
    return False


def _add_site_dirs(dirs):
    """Put ``dirs`` (and what their .pth files add) right after ``sys.path[0]``, the
    FMU's resources folder, so that bundled packages still come first."""
    import site

    before = list(sys.path)
    for d in dirs:
        site.addsitedir(d)
    added = [p for p in sys.path if p not in before]
    rest = [p for p in sys.path if p not in added]
    sys.path[:] = rest[:1] + added + rest[1:]
    return added


def _use_configured_environment():
    """Apply :data:`ENV_VARIABLE` once per process (embedded interpreters only): the
    environment's site-packages replace the interpreter's own, as running that
    environment's python would.  Returns a problem text or ''."""
    if _state["environment"] is not None:
        return _state["environment"]
    problem = ""
    env = os.environ.get(ENV_VARIABLE, "")
    if env and embedded():
        dirs = environment_site_dirs(env)
        if dirs:
            if not _includes_system_site_packages(env):
                import site

                own = set(site.getsitepackages()) | {site.getusersitepackages()}
                sys.path[:] = [p for p in sys.path if p not in own]
            _add_site_dirs(dirs)
        else:
            problem = (f"{ENV_VARIABLE}={env} has no lib/python{_version_tag()}/site-packages "
                       f"(the FMU runs Python {_version_tag()})")
    _state["environment"] = problem
    return problem


def _missing(modules):
    import importlib.util

    missing = []
    for name in modules:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(name)
    return missing


def require(resources, modules, fmu_name="this FMU"):
    """Make ``modules`` importable for the FMU whose resources folder is ``resources``.

    Where they are looked for: what the interpreter finds by itself (its own
    site-packages, ``PYTHONPATH``; an embedded interpreter takes the environment whose
    ``bin/python3`` is first on ``PATH`` as its own).  In an embedded interpreter with
    :data:`ENV_VARIABLE` set, that environment's site-packages replace the interpreter's
    own and nothing else is tried.  Otherwise, in an embedded interpreter only and only
    if a module is missing, the site-packages folders the build recorded, when they
    exist and the Python version matches.  A Python host (fmpy) is never given other
    folders: its environment is its own.  Then the versions are checked
    (:func:`versions_outside_range`): outside the supported range the FMU refuses.

    Raises
    ------
    ImportError
        Naming the missing modules (or the versions outside the supported range), the
        running Python, what the FMU was built with and how to point the FMU at an
        environment.  The message also goes to stderr: a host
        that instantiated the FMU with logging off sees no log message, only the failure.
    """
    problem = _use_configured_environment()
    missing = _missing(modules)
    if problem:
        raise _environment_error(fmu_name, missing, [], problem, read_record(resources))
    record = read_record(resources)
    built = record.get("python", {}) if isinstance(record.get("python"), dict) else {}
    if missing and embedded() and not os.environ.get(ENV_VARIABLE):
        # a C/C++ host only: a Python host's environment is its own, never mixed with the build's
        recorded = [d for d in record.get("site_packages", []) if isinstance(d, str) and os.path.isdir(d)]
        if recorded and str(built.get("version", "")).startswith(_version_tag() + "."):
            _add_site_dirs(recorded)
            missing = _missing(modules)
    broken = []
    if not missing:
        import importlib

        for name in modules:
            try:
                importlib.import_module(name)
            except ImportError as exc:
                broken.append(f"{name} ({exc})")
    if not missing and not broken:
        outside = versions_outside_range(record)
        if not outside:
            return
        raise _version_error(fmu_name, outside, record)
    raise _environment_error(fmu_name, missing, broken, problem, record)


def _minor(version):
    return ".".join(str(version).split(".")[:2])


def installed_versions(names):
    """name -> version of the installed distributions ``names`` (None: not installed),
    read from their metadata (nothing is imported)."""
    from importlib import metadata

    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def versions_outside_range(record):
    """The running Python and packages whose major.minor differs from the build's
    (``resources/python_env.json``: ``python``, ``packages``, and ``optional`` packages
    when installed), as "name running (built with built)" texts.  The supported range
    of each is the major.minor version the FMU was built and tested with."""
    built = record.get("python", {}) if isinstance(record.get("python"), dict) else {}
    outside = []
    if built.get("version") and _minor(built["version"]) != _version_tag():
        outside.append(f"Python {sys.version.split()[0]} (built with {built['version']})")
    wanted = {}
    for key in ("packages", "optional"):
        if isinstance(record.get(key), dict):
            wanted.update(record[key])
    running = installed_versions(sorted(wanted))
    for name, version in sorted(wanted.items()):
        have = running.get(name)
        if have is None and name in record.get("optional", {}):
            continue  # optional (numba): the FMU then takes the numpy path, and says so
        if have is None or _minor(have) != _minor(version):
            outside.append(f"{name} {have or 'unknown'} (built with {version})")
    return outside


def _refusal(message):
    """``message`` on the host's stderr (if it has one) and as the ImportError to raise."""
    try:
        sys.stderr.write(message + "\n")
        sys.stderr.flush()
    except (AttributeError, OSError, ValueError):
        pass
    return ImportError(message)


def _version_error(fmu_name, outside, record):
    tag = _version_tag()
    message = (f"{fmu_name} refuses to run: {', '.join(outside)} "
               f"{'is' if len(outside) == 1 else 'are'} outside the versions it supports (the "
               "major.minor versions it was built and tested with; a different version could give "
               f"different results). Run it in a Python {tag} environment with those versions: set "
               f"{ENV_VARIABLE} to it in a C/C++ host, or use such an environment's Python host.")
    return _refusal(message)


def _environment_error(fmu_name, missing, broken, problem, record):
    tag = _version_tag()
    built = record.get("python", {}) if isinstance(record.get("python"), dict) else {}
    packages = record.get("packages", {}) if isinstance(record.get("packages"), dict) else {}
    what = []
    if missing:
        what.append("cannot import " + ", ".join(missing))
    if broken:
        what.append("cannot load " + "; ".join(broken))
    built_with = ""
    if built:
        built_with = (f" It was built with Python {built.get('version', '?')}"
                      + (" and " + ", ".join(f"{k} {v}" for k, v in sorted(packages.items()))
                         if packages else "") + ".")
    message = (
        f"{fmu_name}: the Python that runs it ({sys.version.split()[0]}, prefix {sys.prefix}) "
        f"{' and '.join(what)}.{built_with}"
        + (f" {problem}." if problem else "")
        + f" Point the FMU at a Python {tag} environment that has them: set {ENV_VARIABLE} to it "
        f"(e.g. {ENV_VARIABLE}=/path/to/venv), or PYTHONPATH to its site-packages "
        f"(/path/to/venv/lib/python{tag}/site-packages), or start the host with its bin/ first "
        f"on PATH. sys.path: {sys.path}")
    return _refusal(message)


def versions_line(names):
    """"Python 3.11.7, numpy 2.4.6, ..." for the running Python and the distributions
    ``names`` (from their metadata; "not installed" for a missing one)."""
    found = installed_versions(names)
    return ", ".join([f"Python {sys.version.split()[0]}"]
                     + [f"{n} {v or 'not installed'}" for n, v in found.items()])


def leave_host_path(resources):
    """In a Python host, take the FMU's ``resources`` folder (which pythonfmu put first
    on ``sys.path`` to import the slave) off ``sys.path`` again: the slave's modules are
    imported by then, and the host's imports must not find the FMU's files.  Returns
    True when an entry was removed."""
    if embedded():
        return False
    target = os.path.realpath(str(resources))
    kept = [p for p in sys.path if not (isinstance(p, str) and p and os.path.realpath(p) == target)]
    removed = len(kept) != len(sys.path)
    sys.path[:] = kept
    return removed


# --------------------------------------------------------------------------------------
# 3. a clean exit
# --------------------------------------------------------------------------------------
def fmu_binary(resources, model_identifier):
    """The FMU binary next to ``resources`` (``../binaries/linux64/<id>.so``)."""
    return os.path.realpath(os.path.join(str(resources), os.pardir, "binaries", "linux64",
                                         model_identifier + ".so"))


def register_clean_exit(resources, model_identifier):
    """Run the FMU binary's ``finalizePythonInterpreter`` at process exit, before the
    binary's own exit handlers (see the module docstring).  Once per binary.

    Returns
    -------
    bool
        True when the handler is registered (now or before); False when the binary is
        not loaded in this process (at build time, or a slave used directly from Python).
    """
    if not sys.platform.startswith("linux"):
        return False
    path = fmu_binary(resources, model_identifier)
    if path in _state["exit_handlers"]:
        return True
    if not os.path.isfile(path):
        return False
    import ctypes

    try:
        binary = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NODELETE | os.RTLD_NOW)
        finalize = ctypes.cast(binary.finalizePythonInterpreter, ctypes.c_void_p)
        cxa_atexit = ctypes.CDLL(None).__cxa_atexit
    except (OSError, AttributeError):
        return False  # not loaded here, or not a pythonfmu binary
    cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    cxa_atexit.restype = ctypes.c_int
    if cxa_atexit(finalize, None, None) != 0:
        return False
    _state["exit_handlers"].add(path)
    return True
