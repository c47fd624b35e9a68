"""The co-simulation master: FMUs coupled by name, as a case file says, stepped with fmpy.

A case file (TOML or JSON) lists the FMUs in order, their parameters, the connections and the
step; the master instantiates each FMU with fmpy's FMU2Slave, initialises them in the listed
order (each one's inputs taken from the outputs of those before it; run_case's
initialization="rounds" does as libcosim does instead), then steps them all
together (Jacobi: every input of a step is an output at the start of that step), and writes a
CSV of every output and an event table in time order. Value references are looked up by name,
never hard-coded.

    description = "standing on a heaving deck"   # optional
    stop_time = 1.2                      # s
    step = 0.001                         # s, the communication step
    tolerance = 1e-6                     # optional: the relative tolerance fmi2SetupExperiment gives
                                         # every FMU (Flier.fmu's integrator; default its own, 1e-10)
    [[fmu]]
    name = "deck"                        # letters, digits, _ and -
    path = "../../build/PlatformMotion.fmu"
    parameters = { "z.amplitude" = 0.05, "z.period" = 2.0 }
    [[fmu]]
    name = "flier"
    path = "../../build/Flier.fmu"
    [fmu.parameters]
    "initial.q" = "stand"                # a named posture of the FMU's model
    "q_ref" = [0.0, 0.0, 0.0, ...]       # or one number per joint: q_ref[1..n]
    b = 60.0                             # or one number for every b[i]
    "b[15]" = 5.0                        # an element wins over its family, in any order
    [[connection]]                       # every variable matching `variables` in both
    from = "deck"
    to = "flier"
    variables = "platform.*"
    [[connection]]                       # or one variable
    from = "flier.platform_wrench.fz"
    to = "boat.wrench.fz"

Paths. A relative `path` is looked up in the case file's folder first, then in the current
working directory; the first file found is used (the shipped cases say "../../build/X.fmu").

Parameters. A key is a variable of the FMU (a parameter or an input), or the name of a family
`name[1..n]` of them (initial.q, initial.dq, q_ref, dq_ref, tau_ff, k, b): a list of n values
sets name[1..n], one number sets every name[i], and for a family of joint angles (unit rad:
initial.q, q_ref) a string names a posture. Named postures travel inside the FMU, in
resources/postures.json ({"model": name, "postures": {name: [q1, ..., qn]}}; `flier build` writes
it from the model's `POSTURES`), and are checked against its number of joints (the length of the family).

Errors. Anything the master cannot run (an unknown key, a wrong type, a list of the wrong
length, an unknown variable or posture, a missing FMU) raises CaseError naming the file, the
line of the key (found by searching the text: tomllib gives no positions) and the fix.
"""
from __future__ import annotations

import copy
import csv
import difflib
import fnmatch
import json
import math
import os
import re
import shutil
import zipfile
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
PROJECT_FMUS = ("Flier", "Bioloid", "PlatformMotion", "ShipDeck", "Boat", "Posture")   # what `flier build` writes
POSTURES_FILE = "resources/postures.json"   # an FMU's named postures (written by `flier build`)
CASE_KEYS = ("description", "stop_time", "step", "tolerance", "fmu", "connection")
FMU_KEYS = ("name", "path", "parameters")
CONNECTION_KEYS = ("from", "to", "variables")
EXAMPLE = {"stop_time": "2.0", "step": "0.001", "tolerance": "1e-6"}


class CaseError(ValueError):
    """A case file that cannot be run, with the reason and the fix."""


# an FMI type's fmpy set call and the conversion of a value to it
SETTERS = {"Real": ("setReal", float), "Integer": ("setInteger", int), "Enumeration": ("setInteger", int),
           "Boolean": ("setBoolean", bool), "String": ("setString", str)}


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

    def setter(self, name: str):
        """(the fmpy set call for variable `name`'s type, the conversion of its values)."""
        v = self.variables[name]
        if v.type not in SETTERS:
            raise CaseError(f"{self.name}.{name}: type {v.type} is not supported")
        call, convert = SETTERS[v.type]
        return getattr(self.fmu, call), convert

    def set(self, name: str, value) -> None:
        call, convert = self.setter(name)
        call([self.vr(name)], [convert(value)])


@dataclass
class CosimResult:
    columns: list[str]
    rows: list[list]
    events: list[tuple]        # (t, signal, before, after), in time order
    completed: bool
    message: str
    paths: dict = field(default_factory=dict)
    stopped_at: float | None = None   # s: where run_case's stop_when ended the run early (None: it did not)


# -- where a key stands in the text ----------------------------------------------------------
class _Text:
    """Finds the line of a key of a case file. tomllib and json give no positions, so each key
    is searched for in the text of its table: the lines before the first table header (top
    level), or from the i-th [[fmu]] / [[connection]] header (with its [fmu.parameters]) to the
    next header. In JSON the i-th FMU's block starts at its "name"; connections are searched
    in the whole text."""

    HEADER = re.compile(r"""^[ \t]*(\[\[?)[ \t]*([A-Za-z0-9_.\-"' ]+?)[ \t]*\]\]?[ \t]*(#.*)?$""")

    def __init__(self, path: Path | None, text: str | None, case: dict | None = None):
        self.path, self.lines = path, (text or "").splitlines()
        self.json = path is not None and path.suffix != ".toml"
        self.blocks: dict[tuple, tuple[int, int]] = {}   # (section, index) -> (first line, end) 0-based
        if self.json:
            self._json_blocks(case or {})
        else:
            self._toml_blocks()

    def _toml_blocks(self) -> None:
        counts: dict[str, int] = {}
        current, start = ("top", 0), 0
        for i, line in enumerate(self.lines):
            m = self.HEADER.match(line)
            if not m:
                continue
            name = m[2].replace('"', "").replace("'", "").replace(" ", "")
            if m[1] == "[" and current[0] != "top" and name.startswith(current[0] + "."):
                continue                                # [fmu.parameters]: still the same [[fmu]]
            self.blocks.setdefault(current, (start, i))
            if m[1] == "[[":
                current = (name, counts.get(name, 0))
                counts[name] = current[1] + 1
            else:
                current = ("table " + name, 0)
            start = i
        self.blocks.setdefault(current, (start, len(self.lines)))

    def _json_blocks(self, case: dict) -> None:
        n = len(self.lines)
        self.blocks[("top", 0)] = (0, n)
        fmus = case.get("fmu") if isinstance(case.get("fmu"), list) else []
        for i, spec in enumerate(fmus):
            name = spec.get("name") if isinstance(spec, dict) else None
            at = 0
            if isinstance(name, str):
                pat = re.compile(r'"name"\s*:\s*%s' % re.escape(json.dumps(name)))
                at = next((k for k, line in enumerate(self.lines) if pat.search(line)), 0)
            self.blocks[("fmu", i)] = (at, n)

    def _pattern(self, key: str) -> re.Pattern:
        if self.json:
            return re.compile(r"%s\s*:" % re.escape(json.dumps(key)))
        quoted = r"""(?:"%s"|'%s')""" % (re.escape(key), re.escape(key))
        def key_part(p):
            return r"""(?:"%s"|'%s'|%s)""" % (re.escape(p), re.escape(p), re.escape(p))
        dotted = r"[ \t]*\.[ \t]*".join(key_part(p) for p in key.split("."))
        return re.compile(r"(?:^|[{,])[ \t]*(?:%s|%s)[ \t]*=" % (quoted, dotted))

    def line(self, key: str | None, block=("top", 0), prefixes=("",)) -> int | None:
        """1-based line of `key` in `block` (or of the block's header), None if not found."""
        first, end = self.blocks.get(block, (0, len(self.lines)))
        if key is not None:
            for prefix in prefixes:
                pat = self._pattern(prefix + key)
                for i in range(first, end):
                    if pat.search(self.lines[i]):
                        return i + 1
        return first + 1 if block != ("top", 0) and block in self.blocks else None

    def error(self, message: str, key: str | None = None, block=("top", 0), prefixes=("",)) -> CaseError:
        where = str(self.path) if self.path is not None else "case"
        line = self.line(key, block, prefixes) if self.lines else None
        return CaseError(f"{where}:{line}: {message}" if line else f"{where}: {message}")


def _did_you_mean(word: str, choices, *, quote=True) -> str:
    """' (did you mean 'x'?)' for the close matches of word among choices, or ''."""
    close = difflib.get_close_matches(word, list(choices), n=3, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) if quote else c for c in close) + "?)"


# -- reading and checking a case ---------------------------------------------------------------
def load_case(path: str | Path) -> dict:
    """Read and check a case file (TOML or JSON).

    Returns the case with each [[fmu]]'s `path` resolved to an absolute path and its
    `parameters` expanded to one value per scalar FMU variable (families and postures written
    out). Raises CaseError (file:line: what is wrong; the fix) for anything that cannot run.
    """
    path = Path(path)
    if not path.is_file():
        raise CaseError(f"case file {str(path)!r} does not exist")
    text = path.read_text()
    try:
        case = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        line = re.search(r"line (\d+)", str(exc))
        raise CaseError(f"{path}:{line[1] + ':' if line else ''} "
                        f"not valid {'TOML' if path.suffix == '.toml' else 'JSON'}: {exc}") from None
    if not isinstance(case, dict):
        raise CaseError(f"case file {path}: the case must be a table of keys ({', '.join(CASE_KEYS)})")
    case["_file"] = str(path)
    return _check(case, _Text(path, text, case))


def _check(case: dict, src: _Text) -> dict:
    for key in case:
        if not key.startswith("_") and key not in CASE_KEYS:
            raise src.error(f"unknown key {key!r}{_did_you_mean(key, CASE_KEYS)}; the keys of a case are "
                            + ", ".join(CASE_KEYS), key)
    for key in ("stop_time", "step", "fmu"):
        if key not in case:
            raise src.error(f"missing '{key}' (see co_sim/master.py for the format)")
    for key in ("stop_time", "step", "tolerance"):
        if key not in case:  # tolerance: optional, each FMU's own default
            continue
        v = case[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            what = "relative, for every FMU's integrator" if key == "tolerance" else "seconds"
            raise src.error(f"'{key}' must be a number > 0 ({what}), got {v!r}; write e.g. {key} = {EXAMPLE[key]}", key)
    if not isinstance(case.get("description", ""), str):
        raise src.error(f"'description' must be a string, got {case['description']!r}", "description")
    fmus = case["fmu"]
    if not isinstance(fmus, list) or not fmus or not all(isinstance(f, dict) for f in fmus):
        raise src.error("'fmu' must be one or more [[fmu]] tables, each with a name and a path", "fmu")
    case.setdefault("connection", [])
    if not isinstance(case["connection"], list) or not all(isinstance(c, dict) for c in case["connection"]):
        raise src.error("'connection' must be [[connection]] tables (from, to, and optionally variables)", "connection")
    variables = {}
    for i, spec in enumerate(fmus):
        block = ("fmu", i)
        for key in spec:
            if not key.startswith("_") and key not in FMU_KEYS:
                raise src.error(f"[[fmu]] {spec.get('name', i + 1)!r}: "
                                f"unknown key {key!r}{_did_you_mean(key, FMU_KEYS)}; "
                                f"the keys of an [[fmu]] are {', '.join(FMU_KEYS)}", key, block)
        name = spec.get("name")
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", name):
            raise src.error(f"[[fmu]] number {i + 1} needs a 'name' of letters, digits, _ and - (no dots: connections "
                            f"write instance.variable), got {name!r}", "name", block)
        if name in variables:
            raise src.error(f"two [[fmu]] are named {name!r}; give each a unique name", "name", block)
        if not isinstance(spec.get("path"), str):
            raise src.error(f"[[fmu]] {name!r} needs a 'path' to its .fmu file (a string), got {spec.get('path')!r}",
                            "path", block)
        params = spec.get("parameters", {})
        if not isinstance(params, dict):
            raise src.error(f"[[fmu]] {name!r}: 'parameters' must be a table of variable = value, got {params!r}",
                            "parameters", block)
        spec["path"] = str(_resolve(spec["path"], name, src, block, case.get("_file")))
        md = _model_description(spec["path"], name, src, block)
        variables[name] = {v.name: v for v in md.modelVariables}
        postures = _postures(spec["path"], name, src, block)
        spec["parameters"] = _expand(_flatten(params), md, variables[name], postures, name, src, block)
    case["_links"] = _links(case["connection"], variables, src)
    return case


def _resolve(text: str, name: str, src: _Text, block, case_file: str | None) -> Path:
    """The FMU file: an absolute path as it is; a relative one in the case file's folder, then in
    the current working directory."""
    p = Path(text).expanduser()
    bases = [Path(case_file).absolute().parent] if case_file and not p.is_absolute() else []
    tried = [p] if p.is_absolute() else list(dict.fromkeys(b / p for b in bases + [Path.cwd()]))
    for candidate in tried:
        if candidate.is_file():
            return candidate.resolve()
    msg = f"FMU {text!r} of instance {name!r} does not exist: tried " + ", ".join(str(t) for t in tried)
    if not p.is_absolute():
        msg += (" (a relative path is relative to the case file's folder, then to the working directory)" if bases
                else " (a case without a file: relative to the working directory)")
    built = ROOT / "build" / p.name
    if p.stem in PROJECT_FMUS and built.is_file():
        folder = Path(case_file).absolute().parent if case_file else Path.cwd()
        rel = Path(os.path.relpath(built, folder)).as_posix() if folder.is_relative_to(ROOT) else str(built)
        msg += f"; {p.name} is one of the project's FMUs, built at {built}: write path = {rel!r}"
    elif p.stem in PROJECT_FMUS:
        msg += f"; {p.name} is one of the project's FMUs: build it with `flier build` (it writes {ROOT / 'build'})"
    elif p.parent.name == "build":
        msg += ("; an FMU in a build/ folder is made by `flier build`: build it with `flier build` (the project's "
                f"FMUs: {', '.join(PROJECT_FMUS)}) or `flier build --urdf FILE` (a URDF model's)")
    else:
        msg += "; check the path or give an absolute one"
    raise src.error(msg, "path", block)


def _model_description(path: str, name: str, src: _Text, block):
    try:
        md = read_model_description(path)
    except Exception as exc:  # a zip without modelDescription.xml, a bad XML, not a zip...
        raise src.error(f"{path} (instance {name!r}) is not an FMU fmpy can read: {exc}", "path", block) from None
    if md.coSimulation is None:
        raise src.error(f"{path} (instance {name!r}) is not a co-simulation FMU", "path", block)
    return md


def _postures(path: str, name: str, src: _Text, block) -> dict | None:
    """The FMU's {"model": name, "postures": {name: [q1, ..., qn]}} from its resources/postures.json
    (in the .fmu archive or an extracted FMU's folder), or None when it carries none."""
    try:
        if Path(path).is_dir():
            file = Path(path) / POSTURES_FILE
            return json.loads(file.read_text()) if file.is_file() else None
        with zipfile.ZipFile(path) as z:
            return json.loads(z.read(POSTURES_FILE)) if POSTURES_FILE in z.namelist() else None
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise src.error(f"{path} (instance {name!r}): its {POSTURES_FILE} cannot be read ({exc}); rebuild the FMU",
                        "path", block) from None


def _flatten(params: dict, prefix: str = "") -> dict:
    """{"z": {"amplitude": 1}} (TOML's reading of an unquoted z.amplitude = 1) -> {"z.amplitude": 1}."""
    out = {}
    for key, value in params.items():
        if isinstance(value, dict):
            out.update(_flatten(value, prefix + key + "."))
        else:
            out[prefix + key] = value
    return out


def _families(variables: dict) -> dict[str, list[str]]:
    """{"k": ["k[1]", ..., "k[n]"]} for every variable family name[i] numbered 1..n."""
    found: dict[str, dict[int, str]] = {}
    for n in variables:
        m = re.fullmatch(r"(.+)\[(\d+)\]", n)
        if m:
            found.setdefault(m[1], {})[int(m[2])] = n
    return {base: [idx[i] for i in sorted(idx)] for base, idx in found.items()
            if sorted(idx) == list(range(1, len(idx) + 1))}


def _expand(params: dict, md, variables: dict, postures: dict | None, inst: str, src: _Text, block) -> dict:
    """One value per scalar variable: a family's list, number or posture written out; an element
    name[i] wins over a value for the whole family name, in whatever order they are written."""
    fmu = Path(md.coSimulation.modelIdentifier + ".fmu").name
    settable = {n for n, v in variables.items() if v.causality in ("parameter", "input")}
    families = {b: m for b, m in _families(variables).items() if set(m) <= settable}
    pre = ("", "parameters.")
    def err(msg, key):
        return src.error(f"[[fmu]] {inst!r} ({fmu}): {msg}", key, block, pre)
    whole, single = {}, {}
    for key, value in params.items():
        if key in variables:
            v = variables[key]
            if key not in settable:
                raise err(f"{key!r} is an {v.causality} of {fmu}, not a parameter or input: it cannot be set", key)
            single[key] = _scalar(value, v, key, err)
        elif key in families:
            members = families[key]
            n = len(members)
            forms = (f"{n} numbers, one number for every {key}[i], or a posture name{_posture_names(postures)}"
                     if _angles(members, variables) else f"{n} numbers or one number for every {key}[i]")
            if isinstance(value, list):
                if len(value) != n:
                    raise err(f"{key!r} has {len(value)} value{'s' * (len(value) != 1)}, but {fmu} has {key}[1..{n}]; "
                              f"give {forms}", key)
                values = [_scalar(x, variables[m], f"{key}[{j + 1}]", err, key)
                          for j, (x, m) in enumerate(zip(value, members))]
            elif isinstance(value, str):
                values = _posture(value, key, members, variables, md, postures, err, forms)
            else:
                values = [_scalar(value, variables[m], key, err) for m in members]
            whole.update(zip(members, values))
        else:
            m = re.fullmatch(r"(.+)\[(\d+)\]", key)
            if m and m[1] in families:
                raise err(f"{key!r}: no such element, {fmu} has {m[1]}[1..{len(families[m[1]])}]", key)
            candidates = sorted(settable) + sorted(families)
            hint = _did_you_mean(key, candidates)
            if not hint:
                scalars = [n for n in sorted(settable) if re.fullmatch(r"(.+)\[(\d+)\]", n) is None]
                hint = "; its parameters and inputs are " + ", ".join(
                    scalars + [f"{b}[1..{len(m)}]" for b, m in sorted(families.items())])
            raise err(f"{key!r} is not a parameter or input of {fmu}{hint}", key)
    return {**whole, **single}


def _angles(members: list[str], variables: dict) -> bool:
    return all(variables[m].unit == "rad" for m in members)


def _scalar(value, v, label: str, err, line_key: str | None = None):
    """The value for one FMU variable of v.type, or a CaseError."""
    kind = {"Real": "a number", "Integer": "an integer", "Enumeration": "an integer", "Boolean": "true or false",
            "String": "a string"}.get(v.type, v.type)
    ok = False
    if v.type == "Real":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif v.type in ("Integer", "Enumeration"):
        ok = not isinstance(value, bool) and (isinstance(value, int)
                                              or (isinstance(value, float) and value.is_integer()))
        value = int(value) if ok else value
    elif v.type == "Boolean":
        ok = isinstance(value, bool)
    elif v.type == "String":
        ok = isinstance(value, str)
    if not ok:
        unit = f" ({v.unit})" if getattr(v, "unit", None) else ""
        raise err(f"{label!r} is {kind}{unit}, got {value!r}", line_key or label)
    return value


def _posture_names(postures: dict | None) -> str:
    return f" ({', '.join(sorted(postures['postures']))})" if postures else ""


def _posture(name: str, family: str, members: list[str], variables: dict, md, postures: dict | None, err,
             forms: str) -> list[float]:
    ident = md.coSimulation.modelIdentifier
    n = len(members)
    if not _angles(members, variables):
        raise err(f"{family!r} = {name!r}: a string names a posture, and {family} is not a family of joint angles; "
                  f"give {forms}", family)
    if postures is None:
        raise err(f"{family!r} = {name!r}: no named postures for modelIdentifier {ident!r} (the FMU carries no "
                  f"{POSTURES_FILE}); give {forms}", family)
    module, postures = postures["model"], postures["postures"]
    if name not in postures:
        raise err(f"{family!r} = {name!r}: unknown posture of {module}{_did_you_mean(name, postures)}; "
                  f"its postures are {', '.join(sorted(postures))}", family)
    q = postures[name]
    if len(q) != n:
        raise err(f"{family!r} = {name!r}: modelIdentifier {ident!r} says {module}, whose postures have {len(q)} "
                  f"joints, but this FMU has {family}[1..{n}]; give {n} numbers", family)
    return [float(x) for x in q]


def _links(connections: list, variables: dict[str, dict], src: _Text) -> list[tuple]:
    """[(source instance, output, destination instance, input)] from the case's connections."""
    out, driven = [], {}
    instances = sorted(variables)
    for j, c in enumerate(connections):
        block = ("connection", j)
        def err(msg, key=None):
            return src.error(f"[[connection]] number {j + 1}: {msg}", key, block)
        for key in c:
            if key not in CONNECTION_KEYS:
                raise err(f"unknown key {key!r}{_did_you_mean(key, CONNECTION_KEYS)}; the keys of a [[connection]] are "
                          + ", ".join(CONNECTION_KEYS), key)
        for key in ("from", "to"):
            if not isinstance(c.get(key), str):
                raise err(f"needs '{key}' (a string), got {c.get(key)!r}", key if key in c else None)
        src_name, dst_name = c["from"], c["to"]
        if "variables" in c:
            pattern = c["variables"]
            if not isinstance(pattern, str):
                raise err(f"'variables' must be a pattern such as \"platform.*\", got {pattern!r}", "variables")
            for key, inst in (("from", src_name), ("to", dst_name)):
                if inst not in variables:
                    hint = _did_you_mean(inst, instances) or (
                        "; with 'variables', 'from' and 'to' name instances (without it, instance.variable)"
                        if "." in inst else "")
                    raise err(f"'{key}' = {inst!r} is not an instance; "
                              f"the instances are {', '.join(instances)}{hint}", key)
            names = [n for n, v in variables[src_name].items()
                     if v.causality == "output" and fnmatch.fnmatchcase(n, pattern)
                     and n in variables[dst_name] and variables[dst_name][n].causality == "input"]
            if not names:
                raise err(f"no output of {src_name!r} matching {pattern!r} is an input of {dst_name!r}", "variables")
            pairs = [(src_name, n, dst_name, n) for n in names]
        else:
            ends = []
            for key, text, role in (("from", src_name, "output"), ("to", dst_name, "input")):
                inst, _, var = text.partition(".")
                if inst not in variables:
                    raise err(f"'{key}' = {text!r}: no instance {inst!r}; the instances are {', '.join(instances)}"
                              f"{_did_you_mean(inst, instances)}", key)
                if not var:
                    raise err(f"'{key}' = {text!r} names an instance: write instance.variable, or add "
                              f"variables = \"pattern\" to connect every matching variable", key)
                v = variables[inst].get(var)
                if v is None or v.causality != role:
                    what = "no variable" if v is None else f"an {v.causality}, not an {role}"
                    role_names = [n for n, x in variables[inst].items() if x.causality == role]
                    raise err(f"'{key}' = {text!r}: {var!r} is {what} of {inst!r}"
                              f"{_did_you_mean(var, role_names)}", key)
                ends.append((inst, var))
            pairs = [(ends[0][0], ends[0][1], ends[1][0], ends[1][1])]
        for s_inst, s_var, d_inst, d_var in pairs:
            if (d_inst, d_var) in driven:
                raise err(f"{d_inst}.{d_var} is already driven by connection number {driven[d_inst, d_var] + 1}; "
                          "an input takes one source", "to")
            driven[d_inst, d_var] = j
        out += pairs
    return out


def _callbacks(messages: list):
    def log(env, instance, status, category, message):
        messages.append((STATUS.get(status, str(status)), message.decode(errors="replace") if message else ""))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


def _instantiate(spec: dict) -> Instance:
    path = Path(spec["path"])        # absolute: resolved by _check
    md = read_model_description(str(path))
    unzip = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=spec["name"])
    inst = Instance(spec["name"], path, fmu, {v.name: v for v in md.modelVariables}, unzip)
    inst._callbacks = _callbacks(inst.messages)  # keep the C callbacks alive
    fmu.instantiate(callbacks=inst._callbacks, loggingOn=True)
    inst.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    return inst


INITIALIZATIONS = ("ordered", "rounds")


def run_case(case: dict | str | Path, *, stop_time: float | None = None, out_dir: str | Path | None = None,
             progress: bool | None = None, initialization: str = "ordered", before_step=None,
             stop_when=None, start_time: float = 0.0) -> CosimResult:
    """Run a case (a file, or a dict as load_case returns or as a case file reads); write
    results.csv and events.csv into out_dir (if given).

    initialization: "ordered" (the FMUs exit initialisation one after another in the case's
    order, each one's inputs from the outputs of those before it) or "rounds" (libcosim's
    fixed-step algorithm: in initialisation mode, N rounds of reading every connected output
    and then setting every input, N the number of FMUs, then every FMU exits; see co_sim/osp.py).
    `before_step(t, instances)`, if given, is called at every communication point after the
    connections' transfer, before the steps (a perturbation, e.g. a push:
    `instances[name].set(variable, value)`).
    `stop_when(t, outputs)`, if given, is called after every step with the step's end time and
    its outputs ({"instance.variable": value}, the row just recorded); when it returns true the
    run ends there, that row the last, and the result's `stopped_at` is t (e.g. a body that
    has fallen: `lambda t, out: out["flier.fallen"] == 1`).
    `start_time` (s) is the experiment's start (fmi2SetupExperiment's startTime): the FMUs
    initialise there (a person re-stood on a moving deck at its motion then) and step to the stop time.
    """
    if initialization not in INITIALIZATIONS:
        raise ValueError(f"initialization = {initialization!r}: give one of {', '.join(INITIALIZATIONS)}")
    if not isinstance(case, dict):
        case = load_case(case)
    else:  # checked again (cheap, and idempotent): a dict may have been built or edited by hand
        file = case.get("_file")
        case = _check(copy.deepcopy(case), _Text(Path(file) if file else None, None))
    where = case.get("_file", "case")
    stop = float(stop_time if stop_time is not None else case["stop_time"])
    h = float(case["step"])
    links = case["_links"]
    instances: dict[str, Instance] = {}
    try:
        for spec in case["fmu"]:
            instances[spec["name"]] = _instantiate(spec)
        try:
            for spec in case["fmu"]:
                inst = instances[spec["name"]]
                inst.fmu.setupExperiment(tolerance=case.get("tolerance"), startTime=float(start_time), stopTime=stop)
                inst.fmu.enterInitializationMode()
                for name, value in spec["parameters"].items():
                    inst.set(name, value)
            initialised = []
            for _ in range(len(instances) if initialization == "rounds" else 0):
                outputs = [instances[s].get([v])[0] for s, v, _, _ in links]  # all read, then all set
                for (_, _, d_inst, d_var), value in zip(links, outputs):
                    instances[d_inst].set(d_var, value)
            for spec in case["fmu"]:  # ordered: each one's inputs from those initialised before it
                inst = instances[spec["name"]]
                if initialization == "ordered":
                    _transfer(links, instances, only_from=initialised, to=inst.name)
                inst.fmu.exitInitializationMode()
                _raise_on_errors(inst, where)
                initialised.append(inst.name)
        except FMICallException as exc:
            bad = [f"{i.name}: {m}" for i in instances.values() for s, m in i.messages if s in ("ERROR", "FATAL")]
            raise CaseError(f"{where}: initialisation failed: " + ("; ".join(bad[-3:]) or str(exc))) from None
        columns = ["t"] + [f"{i.name}.{o}" for i in instances.values() for o in i.outputs]
        rows = [[float(start_time)] + _all_outputs(instances)]
        events = _event_rows(columns, None, rows[0])
        exchange = _Exchange(links, instances, columns)
        bar = Progress(stop, label=Path(where).stem, enabled=progress)
        # every step h, the last one shorter if the stop time is not a multiple of h
        times = np.append(np.arange(float(start_time), stop - 1e-9 * h, h), stop)
        completed, message, stopped_at = True, "stop time reached", None
        for t, t_next in zip(times[:-1], times[1:]):
            exchange.send(rows[-1])
            if before_step is not None:
                before_step(float(t), instances)
            try:
                for inst in instances.values():
                    inst.fmu.doStep(currentCommunicationPoint=float(t), communicationStepSize=float(t_next - t))
            except FMICallException:
                bad = [f"{i.name}: {m}" for i in instances.values() for s, m in i.messages
                       if s in ("DISCARD", "ERROR", "FATAL")]  # a refused step says why with Discard
                completed = False
                message = f"stopped at t = {t:.6f} s: " + ("; ".join(bad[-3:]) or "an FMU refused the step")
                break
            rows.append([float(t_next)] + _all_outputs(instances))
            events += _event_rows(columns, rows[-2], rows[-1])
            bar.update(t_next)
            if stop_when is not None and stop_when(float(t_next), dict(zip(columns, rows[-1]))):
                stopped_at, message = float(t_next), f"stopped early at t = {t_next:.6f} s: stop_when held"
                break
        bar.close()
    finally:
        for inst in instances.values():
            for call in (inst.fmu.terminate, inst.fmu.freeInstance):
                try:
                    call()
                except FMICallException as exc:  # an FMU that refused a step may refuse this too
                    inst.messages.append(("ERROR", f"{call.__name__}: {exc}"))
            shutil.rmtree(inst.unzip_dir, ignore_errors=True)
    # Exact event times lie inside a step, so events of different instances (or signals) found
    # at the same step's end need not be in order: sort, stably (same time: column order).
    events.sort(key=lambda e: e[0])
    result = CosimResult(columns, rows, events, completed, message, stopped_at=stopped_at)
    if out_dir is not None:
        result.paths = write_result(result, out_dir)
    return result


def _transfer(links, instances, *, only_from=None, to=None) -> None:
    for s_inst, s_var, d_inst, d_var in links:
        if (only_from is not None and s_inst not in only_from) or (to is not None and d_inst != to):
            continue
        instances[d_inst].set(d_var, instances[s_inst].get([s_var])[0])


class _Exchange:
    """The connections' Jacobi exchange, planned once: every input is set from the row of
    outputs the master has just read after the step (a link's source is always an output,
    `_links`), one set call per destination and type instead of a get and a set per link.
    All outputs are read before any input is set, as Jacobi stepping means (libcosim's
    fixed-step algorithm does the same)."""

    def __init__(self, links, instances, columns: list[str]):
        index = {name: i for i, name in enumerate(columns)}
        plan: dict[tuple[str, str], tuple[str, list[int], list[int]]] = {}   # (to, type) -> (a variable, ...)
        for s_inst, s_var, d_inst, d_var in links:
            kind = instances[d_inst].variables[d_var].type
            _, columns_of, vrs = plan.setdefault((d_inst, kind), (d_var, [], []))
            columns_of.append(index[f"{s_inst}.{s_var}"])
            vrs.append(instances[d_inst].vr(d_var))
        self.calls = [(*instances[d].setter(var), columns_of, vrs) for (d, _), (var, columns_of, vrs) in plan.items()]

    def send(self, row: list) -> None:
        """Set every connected input from `row` (the outputs as `_all_outputs` read them, after "t")."""
        for setter, convert, columns_of, vrs in self.calls:
            setter(vrs, [convert(row[i]) for i in columns_of])


def _all_outputs(instances) -> list:
    return [x for inst in instances.values() for x in inst.get(inst.outputs)]


def _raise_on_errors(inst: Instance, where: str) -> None:
    errors = [m for s, m in inst.messages if s in ("ERROR", "FATAL")]
    if errors:
        raise CaseError(f"{where}: {inst.name}: " + "; ".join(errors))


EVENT_SIGNALS = (".contact", ".impacts")


def _event_rows(columns, before, after) -> list[tuple]:
    """Changes of contact characters and impact counts between two output rows, at the exact
    event time when the FMU reports one within the step (`<instance>.event.time`,
    `<instance>.impact.time` for impacts), else at the step's end (a compliant sole's contact
    changes with the corners its spheres touch, no event: the last event's time is stale)."""
    out = []
    index = {name: i for i, name in enumerate(columns)}
    for name, new, old in zip(columns[1:], after[1:], before[1:] if before else [None] * (len(after) - 1)):
        if name.endswith(EVENT_SIGNALS) and new != old:
            clock = ".impact.time" if name.endswith(".impacts") else ".event.time"
            exact = index.get(name.split(".", 1)[0] + clock)
            within = exact is not None and before is not None and before[0] < after[exact] <= after[0]
            t = after[exact] if within else after[0]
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
