"""A user's pythonfmu slave class under this project's FMI layer (`flier build --platform FILE`).

pythonfmu's own binary can crash the host at exit (a double free in its interpreter finaliser,
issue 21); this project's layer (native/fmi2_python.c) never finalises the interpreter and
refuses calls once the host's has. The layer calls the `fmi_*` methods of the object
`cosim_slave.fmi_instantiate` returns; `UserSlave` gives them to any `pythonfmu.Fmi2Slave`
subclass, through the methods such a class already has (setup_experiment, do_step, get_real,
set_real, ..., its log queue). Its own errors (an unknown value reference, a wrong type, an
exception in its code) become fmi2Error with the message; the instance stays usable.
"""
from __future__ import annotations

import copy
import math

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
CATEGORY = {OK: "logAll", WARNING: "logStatusWarning", DISCARD: "logStatusDiscard", ERROR: "logStatusError"}
BLANK = {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}


class UserSlave:
    """The FMI calls on a pythonfmu slave instance."""

    def __init__(self, slave):
        self.slave = slave
        self.logging_on = True
        self.messages: list[tuple[int, str, str]] = []
        self.time = math.nan  # the last communication point reached

    def report(self, status: int, text: str) -> int:
        self.messages.append((status, CATEGORY[status], text))
        return status

    def fmi_messages(self) -> list[tuple[int, str, str]]:
        out, self.messages = self.messages, []
        queue = getattr(self.slave, "log_queue", None) or []
        for m in queue:  # pythonfmu's LogMsg(status, category, msg)
            status = min(int(getattr(m.status, "value", m.status)), ERROR)
            if status != OK or self.logging_on:
                out.append((status, str(m.category), str(m.msg)))
        if queue:
            queue.clear()
        return out

    def fmi_set_debug_logging(self, logging_on: int, categories: list[str]) -> int:
        self.logging_on = bool(logging_on)
        return OK

    def fmi_setup_experiment(self, tolerance_defined, tolerance, start, stop_defined, stop) -> int:
        self.slave.setup_experiment(float(start), float(stop) if stop_defined else None,
                                    float(tolerance) if tolerance_defined else None)
        self.time = float(start)
        return OK

    def fmi_enter_initialization_mode(self) -> int:
        self.slave.enter_initialization_mode()
        return OK

    def fmi_exit_initialization_mode(self) -> int:
        self.slave.exit_initialization_mode()
        return OK

    def fmi_do_step(self, t: float, h: float, no_set_prior: int) -> int:
        if not self.slave.do_step(float(t), float(h)):
            name = type(self.slave).__name__
            return self.report(ERROR, f"fmi2DoStep from t = {t:g} s: {name}.do_step returned False")
        self.time = float(t) + float(h)
        return OK

    def fmi_terminate(self) -> int:
        self.slave.terminate()
        return OK

    def fmi_reset(self) -> int:
        return self.report(ERROR, "fmi2Reset: a pythonfmu slave cannot be reset; free the instance and instantiate "
                                  "a new one")

    def fmi_free(self) -> int:
        self.slave = None
        return OK

    def fmi_last_successful_time(self) -> float:
        return self.time

    def fmi_unsupported(self, what: str) -> int:
        return self.report(ERROR, f"{what}: not provided by this FMU")

    def fmi_get(self, fmi_type: str, vrs: list[int]) -> tuple[int, list]:
        try:
            return OK, list(getattr(self.slave, f"get_{fmi_type.lower()}")(vrs))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            self.report(ERROR, f"fmi2Get{fmi_type}({vrs}): {exc!r}; read the value references and types from the "
                               "FMU's modelDescription.xml")
            return ERROR, [BLANK[fmi_type]] * len(vrs)

    def fmi_set(self, fmi_type: str, vrs: list[int], values: list) -> int:
        try:
            getattr(self.slave, f"set_{fmi_type.lower()}")(vrs, values)
            return OK
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            return self.report(ERROR, f"fmi2Set{fmi_type}({vrs}): {exc!r}; set inputs and parameters only, with the "
                                      "types of the FMU's modelDescription.xml")

    def fmi_get_state(self):
        return copy.deepcopy({"slave": self.slave._get_fmu_state(), "time": self.time})

    def fmi_set_state(self, state) -> int:
        if not isinstance(state, dict) or "slave" not in state:
            return self.report(ERROR, "fmi2SetFMUstate: not a state of this FMU (get it with fmi2GetFMUstate)")
        self.slave._set_fmu_state(copy.deepcopy(state["slave"]))
        self.time = state["time"]
        return OK

    def fmi_serialize(self, state) -> bytes:
        import pickle

        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def fmi_deserialize(data: bytes):
        import pickle

        return pickle.loads(data)  # restore only states this FMU wrote (pickle runs code)
