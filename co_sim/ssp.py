"""A case file as an SSP 1.0 package (System Structure and Parameterization, Modelica Association).

`export_ssp(case, out_dir=...)` writes `out_dir/SystemStructure.ssd` with the case's FMUs copied
into `out_dir/resources/`, and the same as one archive, `out_dir/<case>.ssp`: one
<ssd:Component> per [[fmu]] (source resources/<file>.fmu) with a <ssd:Connector> per connected
variable, the case's parameters as an inline <ssv:ParameterSet> of typed values, every connection
as one <ssd:Connection> per scalar pair, and a <ssd:DefaultExperiment> from 0 to the stop time
whose OSP annotation gives the fixed step (libcosim's fixedStep algorithm; other masters take the
step from their own settings).

The case is read by the master's `load_case` and the checks of what the OSP export cannot say
(`co_sim.osp`: a connection between types, a value without an element, libcosim's nanosecond
clock) are the same here: one concept in one place. `co_sim.osp.run_in_libcosim` runs either
file.
"""
from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from fmpy import read_model_description

from co_sim.master import load_case
from co_sim.osp import OSP_TYPES, OspExportError, _check_clock, _number, _typed

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_ANNOTATIONS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
FILE_NAME = "SystemStructure.ssd"
KINDS = {"input": "input", "output": "output", "parameter": "parameter"}


def system_structure_description(case: dict, *, stop_time: float | None = None) -> ET.ElementTree:
    """The SystemStructure.ssd of a checked case (`co_sim.master.load_case`); FMU sources are
    resources/<file name>. Raises OspExportError for what the package cannot say."""
    where = case.get("_file", "case")
    name = Path(where).stem if where != "case" else "case"
    step = float(case["step"])
    stop = float(stop_time if stop_time is not None else case["stop_time"])
    _check_clock(where, step, stop)
    for prefix, uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("osp", OSP_ANNOTATIONS)):
        ET.register_namespace(prefix, uri)
    d, c, v = (lambda tag, ns=ns: f"{{{ns}}}{tag}" for ns in (SSD, SSC, SSV))
    root = ET.Element(d("SystemStructureDescription"), version="1.0", name=name)
    system = ET.SubElement(root, d("System"), name=name, description=case.get("description", ""))
    elements = ET.SubElement(system, d("Elements"))
    variables, connected = {}, {}
    for s_inst, s_var, d_inst, d_var in case["_links"]:
        connected.setdefault(s_inst, []).append(s_var)
        connected.setdefault(d_inst, []).append(d_var)
    sources = _sources(case)
    for spec in case["fmu"]:
        inst = spec["name"]
        variables[inst] = {x.name: x for x in read_model_description(spec["path"]).modelVariables}
        component = ET.SubElement(elements, d("Component"), name=inst, source=sources[inst],
                                  type="application/x-fmu-sharedlibrary")
        names = list(dict.fromkeys(connected.get(inst, [])))
        if names:
            connectors = ET.SubElement(component, d("Connectors"))
            for var in names:
                x = variables[inst][var]
                connector = ET.SubElement(connectors, d("Connector"), name=var, kind=KINDS.get(x.causality, "local"))
                ET.SubElement(connector, c(x.type), **({"unit": x.unit} if x.type == "Real" and x.unit else {}))
        if spec["parameters"]:
            binding = ET.SubElement(ET.SubElement(component, d("ParameterBindings")), d("ParameterBinding"))
            parameter_set = ET.SubElement(ET.SubElement(binding, d("ParameterValues")), v("ParameterSet"),
                                          version="1.0", name="parameters")
            parameters = ET.SubElement(parameter_set, v("Parameters"))
            for var, value in spec["parameters"].items():
                kind = variables[inst][var].type
                text = _typed(value, kind, f"{where}: [[fmu]] {inst!r}: parameter {var!r}")
                ET.SubElement(ET.SubElement(parameters, v("Parameter"), name=var), v(kind), value=text)
    if case["_links"]:
        connections = ET.SubElement(system, d("Connections"))
        for s_inst, s_var, d_inst, d_var in case["_links"]:
            s_type, d_type = variables[s_inst][s_var].type, variables[d_inst][d_var].type
            label = f"{where}: connection {s_inst}.{s_var} -> {d_inst}.{d_var}"
            if s_type != d_type or s_type not in OSP_TYPES:
                raise OspExportError(f"{label}: joins a {s_type} output to a {d_type} input; the package connects "
                                     "variables of one type only (the fmpy master converts): connect variables of "
                                     "the same type")
            ET.SubElement(connections, d("Connection"), startElement=s_inst, startConnector=s_var,
                          endElement=d_inst, endConnector=d_var)
    experiment = ET.SubElement(root, d("DefaultExperiment"), startTime=_number(0.0), stopTime=_number(stop))
    annotation = ET.SubElement(ET.SubElement(experiment, d("Annotations")), c("Annotation"),
                               type="com.opensimulationplatform")
    algorithm = ET.SubElement(annotation, f"{{{OSP_ANNOTATIONS}}}Algorithm")
    ET.SubElement(algorithm, f"{{{OSP_ANNOTATIONS}}}FixedStepAlgorithm", baseStepSize=_number(step))
    tree = ET.ElementTree(root)
    ET.indent(tree)
    return tree


def _sources(case: dict) -> dict[str, str]:
    """resources/<file name> per instance; one file per FMU path, the names made unique."""
    by_path, taken, out = {}, set(), {}
    for spec in case["fmu"]:
        path = str(Path(spec["path"]).resolve())
        if path not in by_path:
            stem, name, k = Path(path).stem, Path(path).name, 1
            while name in taken:
                k += 1
                name = f"{stem}_{k}.fmu"
            taken.add(name)
            by_path[path] = f"resources/{name}"
        out[spec["name"]] = by_path[path]
    return out


def export_ssp(case: str | Path | dict, *, out_dir: str | Path, stop_time: float | None = None) -> Path:
    """Write out_dir/SystemStructure.ssd, out_dir/resources/*.fmu and out_dir/<case>.ssp (the
    archive of both); returns the .ssp's path. Raises CaseError or OspExportError."""
    if not isinstance(case, dict):
        case = load_case(case)
    out = Path(out_dir)
    (out / "resources").mkdir(parents=True, exist_ok=True)
    tree = system_structure_description(case, stop_time=stop_time)
    ssd = out / FILE_NAME
    tree.write(ssd, encoding="utf-8", xml_declaration=True)
    sources = _sources(case)
    for spec in case["fmu"]:
        shutil.copyfile(spec["path"], out / sources[spec["name"]])
    archive = out / f"{tree.getroot().get('name')}.ssp"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(ssd, FILE_NAME)
        for source in sorted(set(sources.values())):
            z.write(out / source, source)
    return archive
