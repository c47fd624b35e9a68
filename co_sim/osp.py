"""A case file as an Open Simulation Platform system structure (`OspSystemStructure.xml`).

`export_osp(case)` writes the case for libcosim (the OSP's co-simulation library, `cosim` and
`libcosimpy`): one <Simulator> per [[fmu]] (its FMU path relative to the XML file, as libcosim
resolves a relative `source` against the file's folder), the case's parameters as typed
<InitialValues>, every connection as one <VariableConnection> per scalar pair, <BaseStepSize>
the case's step, <StartTime> 0 and <EndTime> the stop time, <Algorithm> fixedStep. The case is
read by the master's `load_case`, so its checks, its expansion of families and postures into
one value per scalar variable, and its resolution of the `variables = "pattern"` connections
are the ones the fmpy master runs with (one concept in one place): the export says the same
thing as the case, or fails.

What OSP cannot express is an `OspExportError` naming it (never dropped): a value of a type the
format has no element for (Enumeration), a connection between variables of different types
(libcosim connects equal types only; the fmpy master converts), an integer outside xs:int, a
non-finite number, a step that is not a whole number of nanoseconds (libcosim's clock) or a
stop time that is not a whole number of steps (libcosim's fixed-step algorithm cannot take the
master's shorter last step).

The format is version 0.1 of the schema libcosim ships (namespace OSP_NAMESPACE).

How libcosim steps (its fixed_step_algorithm), compared with co_sim/master.py:
- initialisation: every parameter set in the instantiated state and again in initialisation
  mode, then N rounds (N = number of FMUs) of "read every connected output, set every input"
  in initialisation mode (our FMUs compute their outputs there: fmu_src/cosim_slave.py), then
  every FMU's fmi2ExitInitializationMode. The master's default initialises the FMUs one after
  another in the case's order instead; run_case(..., initialization="rounds") is libcosim's.
  The two differ only when an FMU's outputs in initialisation mode depend on its inputs and
  feed back (the two-way boat: libcosim's boat starts loaded by the flier's weight).
- stepping: Jacobi, as ours: every FMU steps from t to t + h at once (on worker threads), with
  the inputs transferred at the end of the previous step; time in integer nanoseconds.
"""
from __future__ import annotations

import math
import os
import pickle
import re
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from urllib.parse import quote

import numpy as np
from fmpy import read_model_description

from co_sim.master import CaseError, CosimResult, load_case
from flier_model.results import Progress

OSP_NAMESPACE = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
OSP_VERSION = "0.1"
FILE_NAME = "OspSystemStructure.xml"
NANOSECOND = 1e-9                       # libcosim's time resolution, s
INT_RANGE = (-2**31, 2**31 - 1)         # xs:int, the schema's Integer value
OSP_TYPES = ("Real", "Integer", "Boolean", "String")   # the schema's InitialValue elements
LOG_LEVELS = ("TRACE", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL")   # libcosimpy's CosimLogLevel


class OspExportError(CaseError):
    """A case that OSP's system structure cannot express, with the element that cannot be and why."""


def system_structure(case: dict, *, folder: str | Path, stop_time: float | None = None) -> ET.ElementTree:
    """The OspSystemStructure of a case as load_case returns it.

    Args:
        case: a checked case (`co_sim.master.load_case`).
        folder: where the XML file will be; FMU sources are written relative to it.
        stop_time: s, overrides the case's stop time (EndTime).
    Raises:
        OspExportError: a part of the case OSP cannot express, named.
    """
    where = case.get("_file", "case")
    step = float(case["step"])
    stop = float(stop_time if stop_time is not None else case["stop_time"])
    _check_clock(where, step, stop)
    ET.register_namespace("", OSP_NAMESPACE)
    def q(tag):
        return f"{{{OSP_NAMESPACE}}}{tag}"
    root = ET.Element(q("OspSystemStructure"), version=OSP_VERSION)
    ET.SubElement(root, q("StartTime")).text = _number(0.0)
    ET.SubElement(root, q("EndTime")).text = _number(stop)
    ET.SubElement(root, q("BaseStepSize")).text = _number(step)
    ET.SubElement(root, q("Algorithm")).text = "fixedStep"
    simulators = ET.SubElement(root, q("Simulators"))
    variables = {}
    for spec in case["fmu"]:
        name = spec["name"]
        md = read_model_description(spec["path"])
        variables[name] = {v.name: v for v in md.modelVariables}
        sim = ET.SubElement(simulators, q("Simulator"), name=name, source=_source(spec["path"], folder))
        if spec["parameters"]:
            values = ET.SubElement(sim, q("InitialValues"))
            for var, value in spec["parameters"].items():
                kind = variables[name][var].type
                text = _typed(value, kind, f"{where}: [[fmu]] {name!r}: parameter {var!r}")
                iv = ET.SubElement(values, q("InitialValue"), variable=var)
                ET.SubElement(iv, q(kind), value=text)
    if case["_links"]:
        connections = ET.SubElement(root, q("Connections"))
        for s_inst, s_var, d_inst, d_var in case["_links"]:
            s_type, d_type = variables[s_inst][s_var].type, variables[d_inst][d_var].type
            label = f"{where}: connection {s_inst}.{s_var} -> {d_inst}.{d_var}"
            if s_type != d_type:
                raise OspExportError(f"{label}: joins an output of type {s_type} to an input of type {d_type}; "
                                     "libcosim connects variables of one type only (the fmpy master converts): "
                                     "connect variables of the same type")
            if s_type not in OSP_TYPES:
                raise OspExportError(f"{label}: {s_type} variables cannot be connected in OSP (it connects "
                                     f"{', '.join(OSP_TYPES)})")
            c = ET.SubElement(connections, q("VariableConnection"))
            ET.SubElement(c, q("Variable"), simulator=s_inst, name=s_var)
            ET.SubElement(c, q("Variable"), simulator=d_inst, name=d_var)
    tree = ET.ElementTree(root)
    ET.indent(tree)
    return tree


def export_osp(case: str | Path | dict, *, out_dir: str | Path, stop_time: float | None = None) -> Path:
    """Write out_dir/OspSystemStructure.xml for a case file (or a case load_case returned);
    returns its path. Raises CaseError (the case cannot run) or OspExportError (OSP cannot say it)."""
    if not isinstance(case, dict):
        case = load_case(case)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tree = system_structure(case, folder=out, stop_time=stop_time)
    path = out / FILE_NAME
    tree.write(path, encoding="utf-8", xml_declaration=True)
    return path


def run_in_libcosim(structure: str | Path, *, stop_time: float | None = None, progress: bool | None = None,
                    log_level: str = "WARNING", isolated: bool = True) -> CosimResult:
    """Run an OspSystemStructure.xml with libcosim (libcosimpy, the dev extra) and record every
    Real and Integer output of every simulator after each base step, as the fmpy master does.

    Args:
        structure: the XML file, or the folder that holds it.
        stop_time: s (default its EndTime); a whole number of base steps.
        log_level: libcosim's logging threshold, one of LOG_LEVELS.
        isolated: run libcosim in a child Python. libcosim ends its whole process
            (std::terminate) when an FMU refuses its initialisation, since its fixed-step
            algorithm does not catch errors inside its worker threads there (it does while
            stepping); in a child that becomes a RuntimeError with libcosim's message.
    Returns:
        A CosimResult (columns "t", "instance.variable"; no events); a step libcosim could not
        complete ends the rows, with completed False and libcosim's message.
    Raises:
        RuntimeError: libcosimpy is missing, libcosim refused the file (its message: a schema
            violation, an unknown variable, an FMU it cannot load), or it ended its process.
    """
    if log_level not in LOG_LEVELS:
        raise ValueError(f"log_level = {log_level!r}: give one of {', '.join(LOG_LEVELS)}")
    path = Path(structure)
    if path.is_dir():
        path = path / ("SystemStructure.ssd" if (path / "SystemStructure.ssd").is_file() else FILE_NAME)
    if not path.is_file():
        raise RuntimeError(f"{path} does not exist; write it with `flier cosim --export-osp CASE`")
    if progress is None:
        progress = sys.stderr.isatty()
    if not isolated:
        return _run_here(path, stop_time, progress, log_level)
    with tempfile.TemporaryDirectory() as folder:
        answer = Path(folder) / "result.pickle"
        code = ("import pickle, sys; from co_sim.osp import _run_here; from pathlib import Path\n"
                "try: out = ('ok', _run_here(Path(sys.argv[1]), *pickle.loads(bytes.fromhex(sys.argv[2]))))\n"
                "except RuntimeError as exc: out = ('error', str(exc))\n"
                "Path(sys.argv[3]).write_bytes(pickle.dumps(out))\n")
        options = pickle.dumps((stop_time, progress, log_level)).hex()
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p or os.getcwd() for p in sys.path)}  # the same modules
        child = subprocess.Popen([sys.executable, "-c", code, str(path), options, str(answer)], env=env,
                                 stderr=subprocess.PIPE)
        tail = b""
        while chunk := os.read(child.stderr.fileno(), 4096):  # libcosim's log and the progress bar, passed on
            sys.stderr.buffer.write(chunk)
            sys.stderr.flush()
            tail = (tail + chunk)[-8192:]
        child.wait()
        if not answer.is_file():
            text = tail.decode(errors="replace")
            last = re.findall(r"what\(\):\s*(.+)", text) or text.strip().splitlines()[-3:]
            raise RuntimeError(f"libcosim ended its process (exit code {child.returncode}) running {path}: "
                               + " ".join(last))
        kind, value = pickle.loads(answer.read_bytes())
    if kind == "error":
        raise RuntimeError(value)
    return value


def _run_here(path: Path, stop_time: float | None, progress: bool, log_level: str) -> CosimResult:
    """run_in_libcosim in this process."""
    try:
        from libcosimpy._internal import get_last_error_message
        from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        raise RuntimeError("libcosimpy is not installed: pip install libcosimpy (the project's dev extra)") from None
    root = ET.parse(path).getroot()
    if path.suffix == ".ssd":  # an SSP package's (co_sim/ssp.py)
        from co_sim.ssp import OSP_ANNOTATIONS, SSD
        step = float(root.find(f".//{{{OSP_ANNOTATIONS}}}FixedStepAlgorithm").get("baseStepSize"))
        stop = float(stop_time if stop_time is not None else root.find(f"{{{SSD}}}DefaultExperiment").get("stopTime"))
        order = [e.get("name") for e in root.find(f"{{{SSD}}}System/{{{SSD}}}Elements")]
        def create():
            return CosimExecution.from_ssp_file(str(path.parent.resolve()))
    else:
        def q(tag):
            return root.find(f"{{{OSP_NAMESPACE}}}{tag}")
        step = float(q("BaseStepSize").text)
        stop = float(stop_time if stop_time is not None else q("EndTime").text)
        order = [sim.get("name") for sim in q("Simulators")]
        def create():
            return CosimExecution.from_osp_config_file(str(path.resolve()))
    _check_clock(str(path), step, stop)
    log_output_level(CosimLogLevel[log_level])
    try:
        execution = create()
    except AssertionError:  # libcosimpy's way of saying it returned no execution
        raise RuntimeError(f"libcosim refused {path}: {get_last_error_message()}") from None
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    reads, names = [], ["t"]          # (slave index, getter, [value references])
    kinds = {CosimVariableType.REAL.value: observer.last_real_values,
             CosimVariableType.INTEGER.value: observer.last_integer_values}
    # `order`: the case's order, not libcosim's indices
    for info in sorted(execution.slave_infos(), key=lambda i: order.index(i.name.decode())):
        name = info.name.decode()
        for kind, getter in kinds.items():
            outputs = [v for v in execution.slave_variables(info.index)
                       if v.causality == CosimVariableCausality.OUTPUT.value and v.type == kind]
            if outputs:
                reads.append((info.index, getter, [v.reference for v in outputs]))
                names += [f"{name}.{v.name.decode()}" for v in outputs]
    rows, completed, message = [], True, "stop time reached"
    bar = Progress(stop, label=path.parent.name, enabled=progress)
    for _ in range(round(stop / step)):
        if not execution.step():
            t = execution.status().current_time * NANOSECOND
            completed, message = False, f"stopped at t = {t:.6f} s: {get_last_error_message()}"
            break
        t = execution.status().current_time * NANOSECOND
        rows.append([t] + [x for index, getter, refs in reads for x in getter(index, refs)])
        bar.update(t)
    bar.close()
    return CosimResult(names, rows, [], completed, message)


def columns(result: CosimResult) -> dict[str, np.ndarray]:
    """{column: values} of a run, from the first communication point after t = 0 (libcosim's
    observer sees no t = 0; the fmpy master's row at t = 0 is left out)."""
    rows = result.rows[1:] if result.rows and result.rows[0][0] == 0.0 else result.rows
    return {c: np.array([r[i] for r in rows], dtype=float) for i, c in enumerate(result.columns)}


def deviation(a: CosimResult, b: CosimResult, case: dict) -> tuple[float, str]:
    """The largest difference of an output between two runs of a case, over the largest
    magnitude any output of its unit reaches in run b (at least 1), and that output's name.

    Raises:
        ValueError: the runs differ in their outputs, their communication points, or where an
            output is NaN (the ZMP and CoP in flight).
    """
    x, y = columns(a), columns(b)
    if set(x) != set(y) or len(x["t"]) != len(y["t"]) or np.max(np.abs(x["t"] - y["t"]), initial=0.0) > 1e-12:
        raise ValueError("the runs do not record the same outputs at the same communication points")
    units = {f"{spec['name']}.{v.name}": v.unit or "" for spec in case["fmu"]
             for v in read_model_description(spec["path"]).modelVariables}
    largest: dict[str, float] = {}
    for name, values in y.items():
        if name != "t" and np.any(np.isfinite(values)):
            largest[units[name]] = max(largest.get(units[name], 1.0), float(np.nanmax(np.abs(values))))
    worst = (0.0, "")
    for name in sorted(set(x) - {"t"}):
        if (np.isnan(x[name]) != np.isnan(y[name])).any():
            raise ValueError(f"{name} is NaN in one run only")
        d = float(np.nan_to_num(np.abs(x[name] - y[name])).max()) / largest.get(units[name], 1.0)
        worst = max(worst, (d, name))
    return worst


def _check_clock(where: str, step: float, stop: float) -> None:
    ticks = step / NANOSECOND
    if abs(ticks - round(ticks)) > 1e-3:  # 0.001 s is 999999.9999999999 ns in floating point
        raise OspExportError(f"{where}: step = {step!r} s is not a whole number of nanoseconds, libcosim's clock; "
                             "give a step such as 0.001")
    steps = stop / step
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise OspExportError(f"{where}: stop time {stop!r} s is not a whole number of steps of {step!r} s: libcosim's "
                             f"fixed-step algorithm cannot take the fmpy master's shorter last step; give a stop time "
                             f"such as {round(steps) * step:g}")


def _typed(value, kind: str, label: str) -> str:
    """The XML lexical form of a parameter value of FMI type `kind`."""
    if kind == "Real":
        return _number(float(value), label)
    if kind == "Integer":
        if not INT_RANGE[0] <= int(value) <= INT_RANGE[1]:
            raise OspExportError(f"{label} = {value}: outside OSP's Integer range "
                                 f"(xs:int, {INT_RANGE[0]}..{INT_RANGE[1]})")
        return str(int(value))
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "String":
        return str(value)
    raise OspExportError(f"{label} is an {kind}: OSP's initial values are {', '.join(OSP_TYPES)} only; "
                         "leave it at its default or export without it")


def _number(x: float, label: str = "a time") -> str:
    if not math.isfinite(x):
        raise OspExportError(f"{label} = {x}: not a finite number; give a finite value")
    return repr(float(x))


def _source(fmu: str, folder: str | Path) -> str:
    """The FMU's path as a URI reference relative to the XML file's folder (libcosim resolves it
    against the file's location), percent-encoded."""
    rel = Path(os.path.relpath(Path(fmu).resolve(), Path(folder).resolve())).as_posix()
    return quote(rel)
