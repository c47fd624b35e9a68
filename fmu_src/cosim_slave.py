"""The one FMI slave class every FMU of this project derives from, and its FMI policy.

`CoSimSlave` translates FMI calls onto a *core*: an FMI-free object with `ports`, `get`, `set`,
`problems`, `refusal`, `initialized`, `initialize(t0)`, `step(t, h)`, `get_state`, `set_state`
(a `CoSimFlier` from `flier_model.cosim`, or a platform from `flier_model.platforms`).

The FMU's binary is this project's own export library (fmu_src/native/fmi2_python.c), which
forwards every FMI call to one `fmi_*` method here and returns the status that method returns.
So everything an FMI master can do wrong is answered here, in one place, by a message and a
non-fatal status (the Reference-FMUs' habit): an unknown value reference, a write to an output,
a value of the wrong type, a refused value, a call in the wrong state, even an internal error.
The instance keeps working; nothing is fatal.

pythonfmu still provides the variable registry and writes the model description (`to_xml`,
completed here with bounds, unit definitions and InitialUnknowns).
"""
from __future__ import annotations

import importlib
import math
import pickle
import xml.etree.ElementTree as ET
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

CAUSALITY = {"input": Fmi2Causality.input, "parameter": Fmi2Causality.parameter, "output": Fmi2Causality.output}

# FMI 2.0 status codes (fmi2Status); fmi2Fatal is never returned.
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
CATEGORY = {OK: "logAll", WARNING: "logStatusWarning", DISCARD: "logStatusDiscard", ERROR: "logStatusError"}

# The FMI 2.0 co-simulation states this slave distinguishes.
INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED = "instantiated", "initialization mode", "step mode", "terminated"

# Which FMI type each core port kind is, and the Python type a value of it must have.
FMI_TYPE = {"real": "Real", "integer": "Integer"}


def fmi_instantiate(resources: str, instance_name: str, guid: str, visible: int, logging_on: int) -> "CoSimSlave":
    """Called by the export library's fmi2Instantiate: the slave class named in
    resources/slavemodule.txt, instantiated after checking the GUID against the FMU's own
    model description (a mismatch means the master loaded another FMU's description)."""
    folder = Path(resources)
    prebuilt = folder / "flier_model" / "kernel" / "prebuilt"
    if prebuilt.is_dir():  # this FMU's compiled kernel, whichever FMU's flier_model Python imported
        from flier_model.kernel.build import add_prebuilt_folder

        add_prebuilt_folder(prebuilt)
    module = importlib.import_module((folder / "slavemodule.txt").read_text().strip())
    classes = [c for c in vars(module).values()
               if isinstance(c, type) and issubclass(c, CoSimSlave) and c.__module__ == module.__name__]
    user = [c for c in vars(module).values()  # a user's pythonfmu class (flier build --platform)
            if isinstance(c, type) and issubclass(c, Fmi2Slave) and c.__module__ == module.__name__]
    if not classes and len(user) == 1 and (folder / "user_slave.py").is_file():
        from user_slave import UserSlave

        _check_guid(folder, guid)
        return UserSlave(user[0](instance_name=instance_name, resources=str(folder), visible=bool(visible)))
    if len(classes) != 1:
        raise RuntimeError(f"{module.__name__}.py must define exactly one CoSimSlave class, found {len(classes)}")
    _check_guid(folder, guid)
    return classes[0](instance_name=instance_name, resources=str(folder), visible=bool(visible),
                      logging_on=bool(logging_on))


def _check_guid(folder: Path, guid: str) -> None:
    description = folder.parent / "modelDescription.xml"
    if guid and description.is_file():
        own = ET.parse(description).getroot().get("guid")
        if own and own != guid:
            raise RuntimeError(f"GUID {guid} given to fmi2Instantiate is not this FMU's ({own}): "
                               f"the master read another FMU's modelDescription.xml")


class CoSimSlave(Fmi2Slave):
    """Subclasses define `make_core(self)` and the class attributes `author`, `description`."""

    author = "flier project"
    license = "MIT"

    def __init__(self, **kwargs):
        self.logging_on = bool(kwargs.pop("logging_on", True))
        super().__init__(**kwargs)
        self.start_time = 0.0
        self.mode = INSTANTIATED
        self.refused_initialization = ""  # why the last fmi2ExitInitializationMode was refused
        self.tolerance_given = False  # fmi2SetupExperiment set the integrator's tolerance
        self.messages: list[tuple[int, str, str]] = []
        self._initial_cache: tuple = (None, {})  # (values set, outputs in initialisation mode)
        # (the core, {(value reference, type): its port, (type, references): their names})
        self._ports_found: tuple = (None, {})
        self.core = self.make_core()
        for port in self.core.ports:
            self.register_variable(self._variable(port))

    def make_core(self):  # pragma: no cover - every FMU script overrides it
        raise TypeError(f"{type(self).__name__} must define make_core()")

    def _variable(self, port):
        kind = Integer if port.kind == "integer" else Real
        kw = dict(causality=CAUSALITY[port.causality], description=port.description,
                  getter=lambda name=port.name: self.core.get(name))
        if port.causality == "output":
            kw["variability"] = Fmi2Variability.discrete if port.kind == "integer" else Fmi2Variability.continuous
            kw["initial"] = Fmi2Initial.calculated
        else:
            kw["setter"] = lambda value, name=port.name: self.core.set(name, value)
            kw["variability"] = (Fmi2Variability.fixed if port.causality == "parameter"
                                 else Fmi2Variability.discrete if port.kind == "integer"
                                 else Fmi2Variability.continuous)
            if port.causality == "parameter":
                kw["initial"] = Fmi2Initial.exact
        return kind(port.name, **kw)

    # -- messages ------------------------------------------------------------------------------
    def report(self, status: int, text: str) -> int:
        """Queue a message for the master's logger; returns the status. OK-level messages only
        with logging on; warnings and errors always (a refusal the master cannot see is a
        silent wrong number)."""
        if status != OK or self.logging_on:
            self.messages.append((status, CATEGORY[status], text))
        return status

    def fmi_messages(self) -> list[tuple[int, str, str]]:
        out, self.messages = self.messages, []
        return out

    def fmi_set_debug_logging(self, logging_on: int, categories: list[str]) -> int:
        self.logging_on = bool(logging_on)
        return OK

    def _wrong_state(self, call: str, allowed: tuple[str, ...], fix: str) -> int | None:
        if self.mode in allowed:
            return None
        if self.mode == TERMINATED:
            fix = "the FMU was terminated: call fmi2Reset to start again"
        return self.report(ERROR, f"{call} is not allowed in {self.mode} (only in {' or '.join(allowed)}); {fix}")

    # -- the FMI calls -------------------------------------------------------------------------
    def fmi_setup_experiment(self, tolerance_defined: int, tolerance: float, start: float, stop_defined: int,
                             stop: float) -> int:
        refused = self._wrong_state("fmi2SetupExperiment", (INSTANTIATED,),
                                    "call it before fmi2EnterInitializationMode")
        if refused is not None:
            return refused
        if not math.isfinite(start):
            return self.report(ERROR, f"fmi2SetupExperiment: start time {start} is not finite")
        set_tolerance = getattr(self.core, "set_tolerance", None)  # the cores with an integrator
        if tolerance_defined and set_tolerance is not None:
            refusal = set_tolerance(float(tolerance))
            if refusal:
                return self.report(ERROR, f"fmi2SetupExperiment: {refusal} (nothing was changed)")
            self.tolerance_given = True
        self.start_time = float(start)
        return OK

    def fmi_enter_initialization_mode(self) -> int:
        refused = self._wrong_state("fmi2EnterInitializationMode", (INSTANTIATED,),
                                    "call fmi2Reset to start again")
        if refused is not None:
            return refused
        self.mode = INITIALIZATION
        return OK

    def fmi_exit_initialization_mode(self) -> int:
        refused = self._wrong_state("fmi2ExitInitializationMode", (INITIALIZATION,),
                                    "call fmi2EnterInitializationMode first")
        if refused is not None:
            return refused
        problems = self.core.initialize(self.start_time)
        self.refused_initialization = "; ".join(problems)
        if problems:
            # Stay in initialisation mode: a valid value set now, then this call again, succeeds.
            self.report(ERROR, "fmi2ExitInitializationMode refused: " + self.refused_initialization + ". "
                        + self._way_out())
            return ERROR
        self.mode = STEPPING
        settings = getattr(self.core, "settings", None)  # the cores with an integrator
        if settings is not None:
            given = ("fmi2SetupExperiment's" if self.tolerance_given
                     else "the default; fmi2SetupExperiment's replaces it")
            self.report(OK, f"integrator tolerance: rtol = {settings.rtol:g}, atol = {settings.atol:g} ({given}; "
                        "docs/fmi-masters.md says what each tolerance gives)")
        return OK

    def _way_out(self) -> str:
        if self.core.problems:
            names = ", ".join(sorted(self.core.problems))
            return (f"The FMU is still in initialisation mode: set a valid value of {names} and call "
                    f"fmi2ExitInitializationMode again, or call fmi2Reset and set up anew")
        return ("The FMU is still in initialisation mode: set the parameters named to agree and call "
                "fmi2ExitInitializationMode again, or call fmi2Reset and set up anew")

    def fmi_do_step(self, t: float, h: float, no_set_prior: int) -> int:
        if self.mode == INITIALIZATION:
            refused = "; ".join(self.core.problems.values()) or self.refused_initialization
            why = (refused + ". " + self._way_out()) if refused else "call fmi2ExitInitializationMode first"
            return self.report(ERROR, f"fmi2DoStep refused: the FMU is not initialised: {why}")
        refused = self._wrong_state("fmi2DoStep", (STEPPING,), "initialise the FMU first "
                                    "(fmi2EnterInitializationMode, fmi2ExitInitializationMode)")
        if refused is not None:
            return refused
        problems = self.core.step(float(t), float(h))
        if problems:
            for p in problems:
                self.report(DISCARD, p)
            return DISCARD  # the step did not happen; the state is as it was before it
        warnings, status = getattr(self.core, "warnings", []), OK
        while warnings:  # the step ran, with inputs that look wrong: said once, by name
            status = self.report(WARNING, f"fmi2DoStep from t = {t:g} s: " + warnings.pop(0))
        return status

    def fmi_terminate(self) -> int:
        refused = self._wrong_state("fmi2Terminate", (STEPPING,), "terminate only an initialised FMU")
        if refused is not None:
            return refused
        self.mode = TERMINATED
        return OK

    def fmi_reset(self) -> int:
        self.core = self.make_core()
        self.start_time = 0.0
        self.mode = INSTANTIATED
        self.refused_initialization = ""
        self.tolerance_given = False
        return OK

    def fmi_free(self) -> int:
        self.core = None
        return OK

    def fmi_last_successful_time(self) -> float:
        sim = getattr(self.core, "sim", None)
        t = getattr(sim, "t", None) if sim is not None else getattr(self.core, "t", None)
        return float(t) if t is not None else math.nan

    def fmi_unsupported(self, what: str) -> int:
        return self.report(ERROR, f"{what}: not provided by this FMU")

    # -- values --------------------------------------------------------------------------------
    def _variable_for(self, vr: int, fmi_type: str, call: str):
        """The port of value reference `vr` if it has the type `call` expects, else None (reported).
        Found once per core (every window's gets and sets ask for the same references)."""
        core, found = self._ports_found
        if core is not self.core:
            self._ports_found = (self.core, {})
            found = self._ports_found[1]
        port = found.get((vr, fmi_type))
        if port is None:
            port = self._look_up(vr, fmi_type, call)
            if port is not None:
                found[(vr, fmi_type)] = port
        return port

    def _look_up(self, vr: int, fmi_type: str, call: str):
        var = self.vars.get(vr)
        if var is None:
            self.report(ERROR, f"{call}: unknown value reference {vr}; "
                        f"this FMU's references are 0..{len(self.vars) - 1} (read them from its modelDescription.xml)")
            return None
        port = self.core.port[var.name]
        actual = FMI_TYPE[port.kind]
        if actual != fmi_type:
            self.report(ERROR, f"{call}: {var.name} (value reference {vr}) is {'an' if actual[0] in 'I' else 'a'} "
                        f"{actual}; use fmi2{'Set' if 'Set' in call else 'Get'}{actual}")
            return None
        return port

    def fmi_get(self, fmi_type: str, vrs: list[int]) -> tuple[int, list]:
        plans = self._ports_found[1] if self._ports_found[0] is self.core else {}
        names = plans.get((fmi_type, tuple(vrs)))
        if names is not None and self.mode != INITIALIZATION:  # a list asked for before, every reference valid
            get, convert = self.core.get, float if fmi_type == "Real" else int
            return OK, [convert(get(name)) for name in names]
        call = f"fmi2Get{fmi_type}"
        status, values = OK, []
        blank = {"Real": math.nan, "Integer": 0, "Boolean": False, "String": ""}[fmi_type]
        for vr in vrs:
            port = self._variable_for(vr, fmi_type, call)
            if port is None:
                status = ERROR
                values.append(blank)
            else:
                x = self.core.get(port.name)
                if self.mode == INITIALIZATION and port.causality == "output":
                    x = self._initial_outputs().get(port.name, x)
                values.append(float(x) if fmi_type == "Real" else int(x))
        if status == OK:  # the next call with this list skips the look-ups (the master asks it every window)
            self._ports_found[1][(fmi_type, tuple(vrs))] = tuple(self._ports_found[1][(vr, fmi_type)].name
                                                                 for vr in vrs)
        return status, values

    def _initial_outputs(self) -> dict:
        """The outputs in initialisation mode. They are initial unknowns (initial="calculated",
        ModelStructure/InitialUnknowns), which FMI 2.0 has the FMU compute from the values set so
        far when a master asks (libcosim propagates them between FMUs before any exits): the
        outputs fmi2ExitInitializationMode would give now, found by initialising the core and
        restoring it. Empty (the declared start values) while the values set cannot initialise
        it; fmi2ExitInitializationMode says why. Cached on the values set."""
        settable = tuple((n, x) for n, x in self.core.values.items() if self.core.port[n].causality != "output")
        key = (self.start_time, settable)
        if self._initial_cache[0] != key:
            saved = self.core.get_state()
            try:
                ok = not self.core.initialize(self.start_time)
                outputs = {p.name: self.core.get(p.name) for p in self.core.ports if ok and p.causality == "output"}
            finally:
                self.core.set_state(saved)
            self._initial_cache = (key, outputs)
        return self._initial_cache[1]

    def fmi_set(self, fmi_type: str, vrs: list[int], values: list) -> int:
        call = f"fmi2Set{fmi_type}"
        if len(vrs) != len(values):
            return self.report(ERROR, f"{call}: {len(vrs)} value references but {len(values)} values")
        status = OK
        for vr, value in zip(vrs, values):
            port = self._variable_for(vr, fmi_type, call)
            if port is None:
                status = ERROR
            elif port.causality == "output":
                status = self.report(ERROR, f"{call}: {port.name} is an output of this FMU; outputs cannot be set "
                                     "(set an input or a parameter)")
            elif port.causality == "parameter" and self.mode not in (INSTANTIATED, INITIALIZATION):
                status = self.report(ERROR, f"{call}: parameter {port.name} can only be set before "
                                     "fmi2ExitInitializationMode; call fmi2Reset to change it (nothing was changed)")
            elif not self.core.set(port.name, value):
                status = self.report(ERROR, f"{call}: {self.core.refusal}; "
                                     f"{port.name} keeps {_shown(self.core.get(port.name))}")
        return status

    # -- FMU state: everything, pickled ----------------------------------------------------------
    # Serialised states are pickles: restore only states this FMU wrote (pickle runs code).
    def fmi_get_state(self):
        return pickle.loads(pickle.dumps({"mode": self.mode, "start_time": self.start_time,
                                          "core": self.core.get_state()}))  # a deep copy

    def fmi_set_state(self, state) -> int:
        if not isinstance(state, dict) or "core" not in state:
            return self.report(ERROR, "fmi2SetFMUstate: not a state of this FMU (get it with fmi2GetFMUstate)")
        saved = self.core.get_state()
        try:
            self.core.set_state(pickle.loads(pickle.dumps(state["core"])))
        except Exception as exc:  # a state of another FMU: keep ours
            self.core.set_state(saved)
            return self.report(ERROR, f"fmi2SetFMUstate: the state does not fit this FMU ({exc!r}); "
                                      "nothing was changed")
        self.mode, self.start_time = state["mode"], state["start_time"]
        return OK

    @staticmethod
    def fmi_serialize(state) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def fmi_deserialize(data: bytes):
        return pickle.loads(data)

    # pythonfmu's own entry points, used by its builder and by in-process tests
    def do_step(self, current_time, step_size):
        return self.fmi_do_step(current_time, step_size, 0) == OK

    # -- model description: bounds, units and InitialUnknowns, which pythonfmu does not write ---
    def to_xml(self, model_options=dict()) -> Element:
        from flier_model.ports import BASE_UNITS

        root = super().to_xml(model_options)
        units = sorted({p.unit for p in self.core.ports if p.unit})
        unknown = [u for u in units if u not in BASE_UNITS]
        if unknown:
            raise ValueError(f"units {unknown} have no base-unit definition in flier_model/ports.py BASE_UNITS")
        if units:
            defs = Element("UnitDefinitions")
            for u in units:
                base = {k: str(e) for k, e in BASE_UNITS[u].items()}
                SubElement(SubElement(defs, "Unit", {"name": u}), "BaseUnit", base)
            root.insert(list(root).index(root.find("CoSimulation")) + 1, defs)  # FMI 2.0 element order
        by_name = {p.name: p for p in self.core.ports}
        for sv in root.find("ModelVariables"):
            port = by_name[sv.get("name")]
            typ = sv.find("Real") if port.kind == "real" else sv.find("Integer")
            if port.kind == "real" and port.unit:
                typ.set("unit", port.unit)
            for bound in ("min", "max"):
                x = getattr(port, bound)
                if math.isfinite(x):
                    typ.set(bound, f"{x:.16g}" if port.kind == "real" else str(int(x)))
        settings = getattr(self.core, "settings", None)
        if settings is not None and root.find("DefaultExperiment") is None:  # the tolerance it runs with by default
            at = list(root).index(root.find("ModelVariables"))  # FMI 2.0 element order: before ModelVariables
            root.insert(at, Element("DefaultExperiment", {"tolerance": f"{settings.rtol:g}"}))
        self._declare_dependencies(root)
        return root

    def _declare_dependencies(self, root: Element) -> None:
        """ModelStructure with the true dependencies. After fmi2DoStep no output depends on an
        input: every core computes its outputs in `initialize` and `step` only, and setting an
        input changes nothing until the next step (dependencies="": a master sees no algebraic
        loop). In initialisation mode the outputs are computed from every input and parameter
        set (`_initial_outputs`), so each initial unknown lists them all."""
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        if outputs is None:
            return
        index = {sv.get("name"): str(k) for k, sv in enumerate(root.find("ModelVariables"), start=1)}
        known = " ".join(index[p.name] for p in self.core.ports if p.causality in ("input", "parameter"))
        initial = SubElement(structure, "InitialUnknowns")
        for unknown_var in outputs:
            unknown_var.set("dependencies", "")
            SubElement(initial, "Unknown", {"index": unknown_var.get("index"), "dependencies": known})


def _shown(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)
