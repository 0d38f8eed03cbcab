"""Make pythonfmu FMUs run in any FMI host: link the binary to libpython, record the Python.

pythonfmu's FMU binary (``binaries/linux64/<model>.so``) embeds CPython but is not linked
to libpython: it loads in a Python host (fmpy), whose process already holds libpython,
and fails in a C/C++ host with ``undefined symbol: _Py_NoneStruct``.  :func:`prepare_fmu`
post-processes the archive pythonfmu wrote:

* every Linux binary gets the build Python's shared library as a needed library and its
  folder as run path (``patchelf --add-needed libpythonX.Y.so.1.0 --set-rpath LIBDIR``; a
  host's ``LD_LIBRARY_PATH`` still comes first).  In a Python host the dynamic linker
  finds that library already loaded, so nothing changes there;
* ``resources/python_env.json`` records the Python (implementation, version, library)
  and the packages the slave needs (version and the site-packages folder they were
  imported from), and the model description's ``description`` says which Python the FMU
  needs.

The rest happens at run time in the slave (``fmu_src/pyfmu_host.py``): libpython's
symbols made global for extension modules, the Python environment found (or a clear
error), and a clean process exit.  ``patchelf`` (a PyPI wheel) is needed at build time
only; the user of the FMU needs a shared-library CPython of the recorded version with the
recorded packages.
"""

from __future__ import annotations

import importlib
import json
import platform
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from os import PathLike
from pathlib import Path
from typing import Mapping, Sequence
from xml.sax.saxutils import escape

from flexase.errors import InputError

__all__ = [
    "LinkError",
    "PYTHON_RECORD_FILE",
    "find_libpython",
    "find_patchelf",
    "link_binary",
    "prepare_fmu",
    "python_record",
]

PYTHON_RECORD_FILE = "python_env.json"
"""Name of the record in ``resources/`` (read by ``fmu_src/pyfmu_host.py``)."""
_LINUX_BINARY = re.compile(r"binaries/linux64/[^/]+\.so")


class LinkError(InputError):
    """The FMU binaries cannot be linked to libpython (no shared libpython, no patchelf):
    what this machine lacks, with what to install or the option that does without
    (CLI exit status 2, like other bad input)."""


def find_libpython() -> Path:
    """The shared libpython of the running Python.

    Returns
    -------
    pathlib.Path
        e.g. ``/usr/lib/libpython3.11.so.1.0`` (the file the soname names).

    Raises
    ------
    LinkError
        If this Python has no shared library (a statically linked build without the
        separate ``libpythonX.Y`` package).
    """
    version = f"{sys.version_info[0]}.{sys.version_info[1]}"
    abiflags = getattr(sys, "abiflags", "")
    names = [sysconfig.get_config_var("INSTSONAME"), f"libpython{version}{abiflags}.so.1.0",
             sysconfig.get_config_var("LDLIBRARY"), f"libpython{version}{abiflags}.so"]
    names = [n for n in dict.fromkeys(names) if n and ".so" in n]
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    multiarch = sysconfig.get_config_var("MULTIARCH") or ""
    folders = [Path(libdir), Path(libdir) / multiarch] if libdir else []
    folders += [Path(sys.base_prefix) / "lib", Path("/usr/lib") / multiarch, Path("/usr/lib")]
    for folder in folders:
        for name in names:
            candidate = folder / name
            if candidate.is_file():
                return candidate
    raise LinkError(
        f"this Python ({sys.executable}, {platform.python_version()}) has no shared library "
        f"({' or '.join(names)} in {', '.join(str(f) for f in folders)}): the FMUs cannot be "
        "linked to it for C hosts. Use a shared-library CPython (pyenv's, or install the "
        f"distribution's libpython{version} package), or build with --python-host-only.")


def find_patchelf() -> str:
    """Path of the ``patchelf`` program (the PyPI wheel installs it next to python): beside
    this Python, on ``PATH``, or where the installed ``patchelf`` distribution put it.

    Raises
    ------
    LinkError
        If it is not installed.
    """
    beside = Path(sysconfig.get_path("scripts")) / "patchelf"
    found = str(beside) if beside.is_file() else shutil.which("patchelf")
    if not found:  # the wheel's program, where its distribution is importable from
        from importlib.metadata import PackageNotFoundError, files

        try:
            found = next((str(f.locate()) for f in files("patchelf") or () if f.name == "patchelf"
                          and Path(f.locate()).is_file()), None)
        except PackageNotFoundError:
            found = None
    if not found:
        raise LinkError("patchelf not found: it links the FMU binaries to libpython for C hosts; "
                        "'pip install patchelf', or build with --python-host-only")
    return found


def link_binary(binary: bytes, libpython: str | PathLike, patchelf: str | None = None) -> bytes:
    """Return ``binary`` (an ELF shared library) with ``libpython`` as a needed library
    (by its file name, the soname) and its folder as run path.

    Raises
    ------
    LinkError
        If patchelf fails.
    """
    libpython = Path(libpython)
    patchelf = patchelf or find_patchelf()
    with tempfile.TemporaryDirectory(prefix="flexase_link_") as tmp:
        target = Path(tmp) / "binary.so"
        target.write_bytes(binary)
        needed = subprocess.run([patchelf, "--print-needed", str(target)], capture_output=True,
                                text=True, check=False)
        if needed.returncode != 0:
            raise LinkError(f"patchelf cannot read the FMU binary: {needed.stderr.strip()}")
        command = [patchelf, "--set-rpath", str(libpython.parent)]
        if libpython.name not in needed.stdout.split():
            command += ["--add-needed", libpython.name]
        run = subprocess.run(command + [str(target)], capture_output=True, text=True, check=False)
        if run.returncode != 0:
            raise LinkError(f"patchelf failed on the FMU binary: {run.stderr.strip()}")
        return target.read_bytes()


def _package_info(name: str) -> tuple[str, str]:
    """(version, site folder) of an importable package."""
    module = importlib.import_module(name)
    version = str(getattr(module, "__version__", "unknown"))
    origin = Path(module.__file__).resolve().parent
    return version, str(origin.parent if origin.name == name else origin)


def python_record(packages: Sequence[str], *, linked: bool, optional: Sequence[str] = ()) -> dict:
    """What ``resources/python_env.json`` holds for a slave needing ``packages``.

    Parameters
    ----------
    packages : sequence of str
        Top-level packages the slave imports besides the standard library and its
        bundled files (e.g. ``["numpy", "scipy"]``).
    linked : bool
        Whether the binaries are linked to libpython.
    optional : sequence of str
        Packages the slave uses when installed (numba); recorded with the versions
        installed here, which the FMU then requires when they are installed.

    Returns
    -------
    dict
        ``python`` {``implementation``, ``version``, ``library``}, ``packages`` {name:
        version}, ``optional`` {name: version} (those installed here),
        ``site_packages`` (folders the packages were
        imported from, in order), ``linked``.
    """
    from importlib import metadata

    found = {}
    for name in optional:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    versions, folders = {}, []
    for name in packages:
        version, folder = _package_info(name)
        versions[name] = version
        if folder not in folders:
            folders.append(folder)
    library = None
    if linked:
        library = str(find_libpython())
    return {
        "python": {"implementation": platform.python_implementation(),
                   "version": platform.python_version(), "library": library},
        "packages": versions,
        "optional": found,
        "site_packages": folders,
        "linked": bool(linked),
    }


def requirement_text(record: Mapping) -> str:
    """One sentence for the model description: the Python the FMU needs."""
    python = record["python"]
    minor = ".".join(python["version"].split(".")[:2])
    library = f" (shared library {Path(python['library']).name})" if python.get("library") else ""
    packages = ", ".join(f"{k} {v}" for k, v in record["packages"].items())
    optional = ", ".join(f"{k} {v}" for k, v in record.get("optional", {}).items())
    return (f"Runs in {python['implementation']} {minor}{library}"
            + (f" with {packages} (versions it was built with)" if packages else "")
            + (f", and uses {optional} when installed" if optional else "")
            + "; it refuses to instantiate with other major.minor versions"
            + f"; see resources/{PYTHON_RECORD_FILE}.")


def _append_description(xml: str, sentence: str) -> str:
    """Append ``sentence`` to the ``description`` of the ``fmiModelDescription`` element."""
    head = re.search(r"<fmiModelDescription\b[^>]*>", xml)
    if head is None:
        raise InputError("modelDescription.xml has no fmiModelDescription element")
    tag = head.group(0)
    text = escape(sentence, {'"': "&quot;"})
    m = re.search(r'\sdescription="([^"]*)"', tag)
    if m:
        current = m.group(1).rstrip()
        joined = (current + ("" if current.endswith(".") else ".") + " " + text) if current else text
        new_tag = tag[:m.start(1)] + joined + tag[m.end(1):]
    else:
        new_tag = tag.replace("<fmiModelDescription", f'<fmiModelDescription description="{text}"', 1)
    return xml[:head.start()] + new_tag + xml[head.end():]


def prepare_fmu(entries: Mapping[str, bytes], packages: Sequence[str], *, link: bool = True,
                optional: Sequence[str] = ()) -> dict:
    """Post-process the entries of a pythonfmu FMU for non-Python hosts (module docstring).

    Parameters
    ----------
    entries : mapping of str to bytes
        Archive member name -> content, as pythonfmu wrote them.
    packages : sequence of str
        Packages the slave needs (recorded with their versions).
    optional : sequence of str
        Packages the slave uses when installed (:func:`python_record`).
    link : bool
        Link the Linux binaries to libpython (False: record only; the FMU then needs a
        Python host, or ``LD_PRELOAD`` of libpython in a C host).

    Returns
    -------
    dict
        The new entries.

    Raises
    ------
    LinkError
        If ``link`` and this Python has no shared library or patchelf is missing.
    """
    out = dict(entries)
    record = python_record(packages, linked=link, optional=optional)
    if link:
        libpython, patchelf = find_libpython(), find_patchelf()
        for name in sorted(out):
            if _LINUX_BINARY.fullmatch(name):
                out[name] = link_binary(out[name], libpython, patchelf)
    out[f"resources/{PYTHON_RECORD_FILE}"] = (json.dumps(record, indent=2, sort_keys=True)
                                              + "\n").encode("utf-8")
    xml = out["modelDescription.xml"].decode("utf-8")
    out["modelDescription.xml"] = _append_description(xml, requirement_text(record)).encode("utf-8")
    return out
