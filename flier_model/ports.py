"""Declared co-simulation ports and their values, shared by the flier and the platform models.

A model declares its ports once (name, kind, causality, unit, description, default), as a Drake
system declares its ports; `PortValues` holds their values and refuses bad ones without
raising: a refused value keeps the old one and leaves a message in `problems` that names the
variable and the fix, and the model's next step refuses to run until it is fixed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Port:
    """One scalar variable of a co-simulation interface."""

    name: str
    kind: str          # "real" or "integer"
    causality: str     # "input", "parameter" or "output"
    unit: str
    description: str
    start: float = 0.0


class PortValues:
    """Values of declared ports, with validation. Subclasses define `initialized` and may add
    range checks in `check(port, x)`."""

    def __init__(self, ports):
        self.ports = tuple(ports)
        self.port = {p.name: p for p in self.ports}
        self.values: dict[str, float] = {p.name: p.start for p in self.ports}
        self.problems: dict[str, str] = {}

    @property
    def initialized(self) -> bool:
        raise TypeError(f"{type(self).__name__} must define `initialized`")

    def get(self, name: str) -> float:
        return self.values[name]

    def set(self, name: str, value) -> bool:
        """Set an input or parameter; returns whether the value was taken."""
        port = self.port.get(name)
        if port is None or port.causality == "output":
            problem = f"{name!r} is not an input or parameter; outputs cannot be set"
        elif port.causality == "parameter" and self.initialized:
            problem = f"parameter {name!r} can only be set before initialisation (reset the FMU to change it)"
        else:
            try:
                x = float(value)
            except (TypeError, ValueError):
                x = None
            if x is None:
                problem = f"{name} = {value!r} is not a number"
            elif not math.isfinite(x):
                problem = f"{name} = {x} is not finite; give a finite value in {port.unit or 'its unit'}"
            else:
                problem = self.check(port, x)
        if problem:
            self.problems[name] = problem
            return False
        self.problems.pop(name, None)
        self.values[name] = int(x) if port.kind == "integer" else x
        return True

    def check(self, port: Port, x: float) -> str | None:
        return None
