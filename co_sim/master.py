"""The co-simulation master: FMUs coupled by name, as a case file says, stepped with fmpy.

A case file (TOML or JSON) lists the FMUs in order, their parameters, the connections and the
step; the master instantiates each FMU with fmpy's FMU2Slave, initialises them in the listed
order (each one's inputs taken from the outputs of those before it), then steps them all
together (Jacobi: every input of a step is an output at the start of that step), and writes a
CSV of every output and an event table. Value references are looked up by name, never
hard-coded.

    stop_time = 1.2                      # s
    step = 0.001                         # s, the communication step
    [[fmu]]
    name = "deck"
    path = "build/PlatformMotion.fmu"    # relative to the project root
    parameters = { "z.amplitude" = 0.05, "z.period" = 2.0 }
    [[fmu]]
    name = "flier"
    path = "build/Flier.fmu"
    [[connection]]                       # every variable matching `variables` in both
    from = "deck"
    to = "flier"
    variables = "platform.*"
    [[connection]]                       # or one variable
    from = "flier.platform_wrench.fz"
    to = "boat.wrench.fz"
"""
from __future__ import annotations

import csv
import fnmatch
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomllib
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from flier_model.results import Progress

ROOT = Path(__file__).resolve().parent.parent
STATUS = {0: "OK", 1: "WARNING", 2: "DISCARD", 3: "ERROR", 4: "FATAL", 5: "PENDING"}


class CaseError(ValueError):
    """A case file that cannot be run, with the reason and the fix."""


@dataclass
class Instance:
    name: str
    path: Path
    fmu: FMU2Slave
    variables: dict            # name -> fmpy ScalarVariable
    unzip_dir: str
    messages: list = field(default_factory=list)
    outputs: list = field(default_factory=list)

    def vr(self, var: str) -> int:
        return self.variables[var].valueReference

    def get(self, names: list[str]) -> list:
        reals = [n for n in names if self.variables[n].type == "Real"]
        ints = [n for n in names if self.variables[n].type in ("Integer", "Enumeration")]
        values = dict(zip(reals, self.fmu.getReal([self.vr(n) for n in reals]))) if reals else {}
        if ints:
            values.update(zip(ints, self.fmu.getInteger([self.vr(n) for n in ints])))
        return [values[n] for n in names]

    def set(self, name: str, value) -> None:
        v = self.variables[name]
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        elif v.type in ("Integer", "Enumeration"):
            self.fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean([v.valueReference], [bool(value)])
        else:
            raise CaseError(f"{self.name}.{name}: type {v.type} is not supported")


@dataclass
class CosimResult:
    columns: list[str]
    rows: list[list]
    events: list[tuple]
    completed: bool
    message: str
    paths: dict = field(default_factory=dict)


def load_case(path: str | Path) -> dict:
    """Read and check a case file (TOML or JSON)."""
    path = Path(path)
    if not path.is_file():
        raise CaseError(f"case file {str(path)!r} does not exist")
    try:
        case = tomllib.loads(path.read_text()) if path.suffix == ".toml" else json.loads(path.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise CaseError(f"case file {path}: not valid {path.suffix[1:].upper()}: {exc}") from None
    for key in ("stop_time", "step", "fmu"):
        if key not in case:
            raise CaseError(f"case file {path}: missing '{key}' (see co_sim/master.py for the format)")
    for key in ("stop_time", "step"):
        if not isinstance(case[key], (int, float)) or not case[key] > 0:
            raise CaseError(f"case file {path}: '{key}' must be a number > 0, got {case[key]!r}")
    names = [f.get("name") for f in case["fmu"]]
    if any(not isinstance(n, str) for n in names) or len(set(names)) != len(names):
        raise CaseError(f"case file {path}: every [[fmu]] needs a unique 'name', got {names}")
    case.setdefault("connection", [])
    case["_file"] = str(path)
    return case


def _callbacks(messages: list):
    def log(env, instance, status, category, message):
        messages.append((STATUS.get(status, str(status)), message.decode(errors="replace") if message else ""))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


def _instantiate(spec: dict) -> Instance:
    path = Path(spec["path"])
    if not path.is_absolute():
        path = ROOT / path
    if not path.is_file():
        raise CaseError(f"FMU {str(path)!r} of instance {spec['name']!r} does not exist; build it with `flier build`")
    md = read_model_description(str(path))
    unzip = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=spec["name"])
    inst = Instance(spec["name"], path, fmu, {v.name: v for v in md.modelVariables}, unzip)
    inst._callbacks = _callbacks(inst.messages)  # keep the C callbacks alive
    fmu.instantiate(callbacks=inst._callbacks, loggingOn=True)
    inst.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    return inst


def _connections(case: dict, instances: dict[str, Instance]) -> list[tuple]:
    """[(source instance, output, destination instance, input)] from the case's connections."""
    out = []
    for c in case["connection"]:
        src, dst = c.get("from", ""), c.get("to", "")
        if "variables" in c:
            if src not in instances or dst not in instances:
                raise CaseError(f"connection {c}: 'from' and 'to' must name instances {sorted(instances)}")
            pattern = c["variables"]
            names = [n for n in instances[src].outputs if fnmatch.fnmatchcase(n, pattern)
                     and instances[dst].variables.get(n) is not None and instances[dst].variables[n].causality == "input"]
            if not names:
                raise CaseError(f"connection {c}: no output of {src!r} matching {pattern!r} is an input of {dst!r}")
            out += [(src, n, dst, n) for n in names]
        else:
            s_inst, _, s_var = src.partition(".")
            d_inst, _, d_var = dst.partition(".")
            for inst, var, role in ((s_inst, s_var, "output"), (d_inst, d_var, "input")):
                if inst not in instances:
                    raise CaseError(f"connection {c}: unknown instance {inst!r}; instances are {sorted(instances)}")
                v = instances[inst].variables.get(var)
                if v is None or v.causality != role:
                    raise CaseError(f"connection {c}: {inst}.{var} is not an {role} of {instances[inst].path.name}")
            out.append((s_inst, s_var, d_inst, d_var))
    return out


def run_case(case: dict | str | Path, *, stop_time: float | None = None, out_dir: str | Path | None = None,
             progress: bool | None = None) -> CosimResult:
    """Run a case; write results.csv and events.csv into out_dir (if given)."""
    if not isinstance(case, dict):
        case = load_case(case)
    stop = float(stop_time if stop_time is not None else case["stop_time"])
    h = float(case["step"])
    instances: dict[str, Instance] = {}
    try:
        for spec in case["fmu"]:
            instances[spec["name"]] = _instantiate(spec)
        links = _connections(case, instances)
        for spec in case["fmu"]:
            inst = instances[spec["name"]]
            inst.fmu.setupExperiment(startTime=0.0, stopTime=stop)
            inst.fmu.enterInitializationMode()
            for name, value in spec.get("parameters", {}).items():
                if name not in inst.variables or inst.variables[name].causality not in ("parameter", "input"):
                    raise CaseError(f"{inst.name}: {name!r} is not a parameter or input of {inst.path.name}")
                inst.set(name, value)
        initialised = []
        for spec in case["fmu"]:  # in order: each one's inputs from those initialised before it
            inst = instances[spec["name"]]
            _transfer(links, instances, only_from=initialised, to=inst.name)
            inst.fmu.exitInitializationMode()
            _raise_on_errors(inst)
            initialised.append(inst.name)
        columns = ["t"] + [f"{i.name}.{o}" for i in instances.values() for o in i.outputs]
        rows = [[0.0] + _all_outputs(instances)]
        events = _event_rows(columns, None, rows[0])
        bar = Progress(stop, label=Path(case.get("_file", "case")).stem, enabled=progress)
        # every step h, the last one shorter if the stop time is not a multiple of h
        times = np.append(np.arange(0.0, stop - 1e-9 * h, h), stop)
        completed, message = True, "stop time reached"
        for t, t_next in zip(times[:-1], times[1:]):
            _transfer(links, instances)
            try:
                for inst in instances.values():
                    inst.fmu.doStep(currentCommunicationPoint=float(t), communicationStepSize=float(t_next - t))
            except FMICallException:
                bad = [f"{i.name}: {m}" for i in instances.values() for s, m in i.messages if s in ("ERROR", "FATAL")]
                completed, message = False, f"stopped at t = {t:.6f} s: " + ("; ".join(bad[-3:]) or "an FMU refused the step")
                break
            rows.append([float(t_next)] + _all_outputs(instances))
            events += _event_rows(columns, rows[-2], rows[-1])
            bar.update(t_next)
        bar.close()
    finally:
        for inst in instances.values():
            for call in (inst.fmu.terminate, inst.fmu.freeInstance):
                try:
                    call()
                except FMICallException as exc:  # an FMU that refused a step may refuse this too
                    inst.messages.append(("ERROR", f"{call.__name__}: {exc}"))
            shutil.rmtree(inst.unzip_dir, ignore_errors=True)
    result = CosimResult(columns, rows, events, completed, message)
    if out_dir is not None:
        result.paths = write_result(result, out_dir)
    return result


def _transfer(links, instances, *, only_from=None, to=None) -> None:
    for s_inst, s_var, d_inst, d_var in links:
        if (only_from is not None and s_inst not in only_from) or (to is not None and d_inst != to):
            continue
        instances[d_inst].set(d_var, instances[s_inst].get([s_var])[0])


def _all_outputs(instances) -> list:
    return [x for inst in instances.values() for x in inst.get(inst.outputs)]


def _raise_on_errors(inst: Instance) -> None:
    errors = [m for s, m in inst.messages if s in ("ERROR", "FATAL")]
    if errors:
        raise CaseError(f"{inst.name}: " + "; ".join(errors))


EVENT_SIGNALS = (".contact", ".impacts")


def _event_rows(columns, before, after) -> list[tuple]:
    """Changes of contact characters and impact counts between two output rows, at the exact
    event time when the FMU reports one (`<instance>.event.time`, `<instance>.impact.time` for
    impacts), else at the step's end."""
    out = []
    index = {name: i for i, name in enumerate(columns)}
    for name, new, old in zip(columns[1:], after[1:], before[1:] if before else [None] * (len(after) - 1)):
        if name.endswith(EVENT_SIGNALS) and new != old:
            clock = ".impact.time" if name.endswith(".impacts") else ".event.time"
            exact = index.get(name.split(".", 1)[0] + clock)
            t = after[exact] if exact is not None and before is not None else after[0]
            out.append((t, name, old, new))
    return out


def write_result(result: CosimResult, out_dir: str | Path) -> dict:
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    paths = {"results": d / "results.csv", "events": d / "events.csv"}
    with open(paths["results"], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(result.columns)
        for row in result.rows:
            w.writerow([f"{x:.12g}" if isinstance(x, float) else x for x in row])
    with open(paths["events"], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "signal", "before", "after"])
        for t, name, old, new in result.events:
            w.writerow([f"{t:.6f}", name, "" if old is None else old, new])
    return paths
