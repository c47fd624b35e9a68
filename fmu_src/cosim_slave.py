"""The one pythonfmu class every FMU of this project derives from.

It translates FMI calls onto a *core*: an FMI-free object with `ports`, `get`, `set`,
`problems`, `initialize(t0)`, `step(t, h)`, `get_state`, `set_state` (a `CoSimFlier` from
`flier_model.cosim`, or a platform from `co_sim.platforms`). No Python exception leaves it:
pythonfmu turns one into fmi2Fatal, which kills the instance. Every problem is logged with
fmi2Error status; a refused value (setter) or a failed initialisation returns fmi2OK, as
pythonfmu can fail those calls only fatally, and the next doStep returns fmi2Discard.
"""
from __future__ import annotations

import pickle
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

CAUSALITY = {"input": Fmi2Causality.input, "parameter": Fmi2Causality.parameter, "output": Fmi2Causality.output}


class CoSimSlave(Fmi2Slave):
    """Subclasses define `make_core(self)` and the class attributes `author`, `description`."""

    author = "flier project"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.start_time = 0.0
        self.core = self.make_core()
        for port in self.core.ports:
            self.register_variable(self._variable(port))

    def make_core(self):  # pragma: no cover - every FMU script overrides it
        raise TypeError(f"{type(self).__name__} must define make_core()")

    def _variable(self, port):
        kind = Integer if port.kind == "integer" else Real
        kw = dict(causality=CAUSALITY[port.causality], description=f"{port.description}" + (f" [{port.unit}]" if port.unit else ""),
                  getter=lambda name=port.name: self.core.get(name))
        if port.causality == "output":
            kw["variability"] = Fmi2Variability.discrete if port.kind == "integer" else Fmi2Variability.continuous
            kw["initial"] = Fmi2Initial.calculated
        else:
            kw["setter"] = lambda value, name=port.name: self._set(name, value)
            kw["variability"] = (Fmi2Variability.fixed if port.causality == "parameter"
                                 else Fmi2Variability.discrete if port.kind == "integer" else Fmi2Variability.continuous)
            if port.causality == "parameter":
                kw["initial"] = Fmi2Initial.exact
        return kind(port.name, **kw)

    def _set(self, name, value) -> None:
        try:
            if not self.core.set(name, value):
                self.log(self.core.refusal or f"{name}: value refused", Fmi2Status.error)
        except Exception as exc:  # never let an exception become fmi2Fatal
            self.log(f"setting {name} failed: {exc!r}", Fmi2Status.error)

    # -- FMI calls ---------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = float(start_time)

    def exit_initialization_mode(self):
        try:
            problems = self.core.initialize(self.start_time)
        except Exception as exc:
            problems = [f"initialisation failed: {exc!r}"]
        for p in problems:
            self.log(p, Fmi2Status.error)

    def do_step(self, current_time, step_size):
        try:
            problems = self.core.step(float(current_time), float(step_size))
        except Exception as exc:
            problems = [f"internal error in do_step: {exc!r}"]
        for p in problems:
            self.log(p, Fmi2Status.error)
        return not problems

    # -- FMU state: everything, pickled ------------------------------------------------------
    # Serialised states are pickles: restore only states this FMU wrote (pickle runs code).
    def _get_fmu_state(self):
        return pickle.loads(pickle.dumps(self.core.get_state()))  # a deep copy

    def _set_fmu_state(self, state):
        try:
            self.core.set_state(pickle.loads(pickle.dumps(state)))
        except Exception as exc:
            self.log(f"restoring the FMU state failed: {exc!r}", Fmi2Status.error)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        return pickle.loads(data)

    # -- model description: units and InitialUnknowns, which pythonfmu does not write -------
    def to_xml(self, model_options=dict()) -> Element:
        root = super().to_xml(model_options)
        units = sorted({p.unit for p in self.core.ports if p.unit})
        if units:
            defs = Element("UnitDefinitions")
            for u in units:
                SubElement(defs, "Unit", {"name": u})
            root.insert(list(root).index(root.find("CoSimulation")) + 1, defs)  # FMI 2.0 element order
        by_name = {p.name: p for p in self.core.ports}
        for sv in root.find("ModelVariables"):
            port = by_name[sv.get("name")]
            typ = sv.find("Real")
            if typ is not None and port.unit:
                typ.set("unit", port.unit)
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        if outputs is not None:
            initial = SubElement(structure, "InitialUnknowns")
            for unknown in outputs:
                SubElement(initial, "Unknown", {"index": unknown.get("index")})
        return root
