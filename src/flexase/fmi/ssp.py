"""The closed-loop SSP 1.0 archive of a plant FMU and a controller FMU, connected by signal name.

``ClosedLoop.ssp`` holds ``SystemStructure.ssd`` and ``resources/*.fmu``: plant outputs feed
the controller inputs of the same name and controller outputs feed the plant inputs of the
same name (:func:`flexase.fmi.connect.connect_by_name`).
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, tostring

from flexase.errors import InputError
from flexase.fmi.archive import write_deterministic_zip
from flexase.fmi.connect import connect_by_name
from flexase.fmi.slaves.pyfmu_checks import base_unit  # the FMUs' own unit parser

__all__ = ["SSP_NAME", "build_ssp", "default_experiment"]

SSP_NAME = "ClosedLoop.ssp"
FALLBACK_EXPERIMENT = (0.0, 10.0, 0.01)
"""(start, stop, step) [s] when neither FMU's DefaultExperiment gives them."""
_OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"


def default_experiment(plant_md, controller_md) -> tuple[float, float, float]:
    """(start, stop, communication step) [s] of the closed loop: each from the plant's
    DefaultExperiment, else the controller's, else :data:`FALLBACK_EXPERIMENT`.

    Parameters
    ----------
    plant_md, controller_md : fmpy.model_description.ModelDescription
    """
    out = []
    for attr, fallback in zip(("startTime", "stopTime", "stepSize"), FALLBACK_EXPERIMENT):
        values = [getattr(md.defaultExperiment, attr, None) for md in (plant_md, controller_md)
                  if md.defaultExperiment is not None]
        out.append(next((float(v) for v in values if v is not None), fallback))
    return out[0], out[1], out[2]


def build_ssp(
    plant_fmu: str | PathLike,
    controller_fmu: str | PathLike,
    out_path: str | PathLike,
    *,
    name: str = "ClosedLoop",
) -> Path:
    """Write an SSP 1.0 archive connecting plant and controller by signal name.

    Parameters
    ----------
    plant_fmu, controller_fmu : str or path-like
        The two co-simulation FMUs (copied into ``resources/``).
    out_path : str or path-like
        The ``.ssp`` file.
    name : str, optional
        System name.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    flexase.errors.InputError
        If a controller input has no plant output of that name, a controller output no
        plant input of that name, or connected signals disagree in type or unit
        (see :func:`flexase.fmi.connect.connect_by_name`).

    Notes
    -----
    Components are listed plant first.  Each component declares its connected
    connectors; the plant also declares its other Real outputs and its Boolean
    ``diverged`` output (if any) as unconnected outputs, so SSP tools record them.
    Unconnected plant inputs are not declared (they keep their start values).  Units are
    declared in ``ssd:Units`` when their SI form can be parsed, otherwise the connector
    carries no unit.
    """
    from fmpy import read_model_description

    plant_fmu, controller_fmu = Path(plant_fmu), Path(controller_fmu)
    pmd = read_model_description(str(plant_fmu))
    cmd = read_model_description(str(controller_fmu))
    links = connect_by_name(pmd, cmd)
    pname = pmd.coSimulation.modelIdentifier
    cname = cmd.coSimulation.modelIdentifier
    if pname == cname:
        cname += "_controller"

    ns_ssd = "http://ssp-standard.org/SSP1/SystemStructureDescription"
    ns_ssc = "http://ssp-standard.org/SSP1/SystemStructureCommon"
    from flexase import __version__ as flexase_version  # noqa: PLC0415

    root = Element("ssd:SystemStructureDescription", {
        "xmlns:ssd": ns_ssd, "xmlns:ssc": ns_ssc, "xmlns:osp": _OSP_NS, "version": "1.0", "name": name,
        "generationTool": f"flexase {flexase_version}",
    })
    system = SubElement(root, "ssd:System", {
        "name": name,
        "description": f"{pname} and {cname} in closed loop, signals connected by name",
    })
    elements = SubElement(system, "ssd:Elements")
    used_units: dict[str, dict[str, str]] = {}  # unit -> its BaseUnit attributes

    def connector(parent: Element, cname_: str, kind: str, vtype: str, unit: str | None) -> None:
        c = SubElement(parent, "ssd:Connector", {"name": cname_, "kind": kind})
        attrs = {}
        if vtype == "Real" and unit:
            base = base_unit(unit)
            if base is not None:
                used_units[unit] = base
                attrs["unit"] = unit
        SubElement(c, f"ssc:{vtype}", attrs)

    for comp_name, fmu, role in ((pname, plant_fmu, "plant"), (cname, controller_fmu, "controller")):
        comp = SubElement(elements, "ssd:Component", {
            "name": comp_name, "type": "application/x-fmu-sharedlibrary",
            "source": f"resources/{fmu.name}",
        })
        conns = SubElement(comp, "ssd:Connectors")
        for link in links:
            if role == "plant":
                kind = "output" if link.source == "plant" else "input"
            else:
                kind = "input" if link.source == "plant" else "output"
            connector(conns, link.name, kind, "Real", link.unit)
        if role == "plant":  # unconnected plant outputs too, so that SSP runs record them
            linked = {lk.name for lk in links}
            for v in pmd.modelVariables:
                if v.causality == "output" and v.name not in linked and (
                        v.type == "Real" or (v.type == "Boolean" and v.name == "diverged")):
                    connector(conns, v.name, "output", v.type, v.unit if v.type == "Real" else None)

    connections = SubElement(system, "ssd:Connections")
    for link in links:
        start, end = (pname, cname) if link.source == "plant" else (cname, pname)
        SubElement(connections, "ssd:Connection", {
            "startElement": start, "startConnector": link.name,
            "endElement": end, "endConnector": link.name,
        })
    if used_units:
        units = SubElement(root, "ssd:Units")
        for unit in sorted(used_units):
            SubElement(SubElement(units, "ssc:Unit", {"name": unit}), "ssc:BaseUnit", used_units[unit])
    start_s, stop_s, step_s = default_experiment(pmd, cmd)
    experiment = SubElement(root, "ssd:DefaultExperiment", {"startTime": repr(start_s), "stopTime": repr(stop_s)})
    annotation = SubElement(SubElement(experiment, "ssd:Annotations"), "ssc:Annotation",
                            {"type": "com.opensimulationplatform"})
    algorithm = SubElement(annotation, "osp:Algorithm")  # no attributes: libcosim reads every child
    SubElement(algorithm, "osp:FixedStepAlgorithm", {"baseStepSize": repr(step_s)})

    from xml.dom.minidom import parseString

    ssd = parseString(tostring(root, encoding="unicode")).toprettyxml(indent="  ", encoding="UTF-8")
    entries = {
        "SystemStructure.ssd": ssd,
        f"resources/{plant_fmu.name}": plant_fmu.read_bytes(),
        f"resources/{controller_fmu.name}": controller_fmu.read_bytes(),
    }
    if plant_fmu.name == controller_fmu.name:
        raise InputError(f"plant and controller FMUs have the same file name {plant_fmu.name}")
    return write_deterministic_zip(out_path, entries, first=["SystemStructure.ssd"])

