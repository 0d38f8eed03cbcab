#!/usr/bin/env python
"""Build the flexase FMUs and the closed-loop SSP.

Usage::

    python build_fmu.py [--model models/flying_wing.toml] [--spec FILE | --controller controller.npz]
                        [--out dist/] [--plant-fmu FILE] [--python-host-only]

Writes ``HinfController.fmu``, ``FlexibleAircraft.fmu`` (the plant for ``--model``, unless
``--plant-fmu`` gives an existing one) and ``ClosedLoop.ssp``.  Without ``--controller`` the
H-infinity controller is designed for the model at its trim on the plant FMU's default basis
with the design file ``--spec`` (default: ``<model>_hinf.toml`` beside the model file;
:func:`flexase.analyses.design.design_controller_file`) and written to ``OUT/controller.npz``
first.  The FMU binaries are linked to this Python's shared libpython so that C/C++ hosts can
load them (``--python-host-only``: leave them as pythonfmu wrote them, for Python hosts only).
Rebuilding from the same inputs gives byte-identical files.
The work is done by :mod:`flexase.fmi.build`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default="models/flying_wing.toml",
                        help="aircraft model file for the plant FMU (default: %(default)s)")
    parser.add_argument("--controller", default=None,
                        help="controller .npz (flexase.fmi.controller_file format); "
                             "default: design one for --model")
    parser.add_argument("--spec", default=None,
                        help="H-infinity design file (TOML) of the controller designed when --controller is "
                             "omitted; default: <model>_hinf.toml beside the model file")
    parser.add_argument("--out", default="dist", help="output folder (default: %(default)s)")
    parser.add_argument("--plant-fmu", default=None,
                        help="use this existing plant FMU instead of building one")
    parser.add_argument("--python-host-only", action="store_true",
                        help="do not link the FMU binaries to this Python's libpython (the FMUs then "
                             "run in Python hosts such as fmpy, or in C hosts with libpython preloaded)")
    args = parser.parse_args(argv)

    from flexase.errors import FlexaseError
    from flexase.fmi.build import build_all
    from flexase.threads import limit_blas_threads

    limit_blas_threads()

    if args.spec is not None and args.controller is not None:
        parser.error("give --spec (design a controller) or --controller (use one), not both")
    try:
        controller = args.controller
        if controller is None:
            from flexase.analyses.design import design_controller_file

            Path(args.out).mkdir(parents=True, exist_ok=True)
            controller = Path(args.out) / "controller.npz"
            result = design_controller_file(args.model, controller, args.spec)
            print(f"designed H-infinity controller ({result.spec.path}): gamma {result.gamma:.4g} (optimum "
                  f"{result.gamma_opt:.4g}), {result.order}-state design model; with the full-order model: "
                  f"closed-loop max Re {result.poles_full.real.max():.4f} 1/s, weighted norm "
                  f"{result.hinf_norm_full:.4g}")
        report = build_all(args.model, controller, args.out, plant_fmu=args.plant_fmu,
                           python_host_only=args.python_host_only)
    except (FileNotFoundError, FlexaseError) as exc:  # a missing or bad input file, a failed design
        print(f"build_fmu: error: {exc}", file=sys.stderr)
        return 1
    for notice in report.notices:
        print(f"notice: {notice}")
    for path in (report.controller_fmu, report.plant_fmu, report.ssp):
        if path is not None:
            print(f"wrote {Path(path)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
