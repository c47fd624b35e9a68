"""Declared co-simulation ports and their values, shared by the flier and the platform models.

A model declares its ports once (name, kind, causality, unit, description, default), as a Drake
system declares its ports; `PortValues` holds their values and refuses bad ones without
raising: a refused value keeps the old one and leaves a message in `problems` that names the
variable and the fix, and the model's next step refuses to run until it is fixed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

# The 18 signals of a platform (object) frame's motion: pose (Z-Y-X angles), twist and their
# accelerations, world axes. The flier's inputs and every platform's outputs.
POSE = ("x", "y", "z", "roll", "pitch", "yaw")
TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")
ACCELERATION = ("ax", "ay", "az", "alphax", "alphay", "alphaz")
PLATFORM_SIGNALS = tuple(f"platform.{n}" for n in POSE + TWIST + ACCELERATION)
PLATFORM_UNITS = ("m",) * 3 + ("rad",) * 3 + ("m/s",) * 3 + ("rad/s",) * 3 + ("m/s2",) * 3 + ("rad/s2",) * 3


@dataclass(frozen=True)
class Port:
    """One scalar variable of a co-simulation interface."""

    name: str
    kind: str          # "real" or "integer"
    causality: str     # "input", "parameter" or "output"
    unit: str
    description: str
    start: float = 0.0
    min: float = -math.inf   # inclusive bounds; the FMU refuses values outside them and the
    max: float = math.inf    # model description declares them, so a tool can check first

    def bounds_text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if math.isfinite(self.min) and math.isfinite(self.max):
            return f"[{_number(self.min)}, {_number(self.max)}]{unit}"
        if math.isfinite(self.min):
            return f">= {_number(self.min)}{unit}"
        if math.isfinite(self.max):
            return f"<= {_number(self.max)}{unit}"
        return f"any finite value{unit}"


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


# Base-unit exponents (kg, m, s, rad) of every unit a port may have, for the model
# description's UnitDefinitions; a port with a unit not listed here fails the build.
BASE_UNITS = {
    "m": {"m": 1}, "rad": {"rad": 1}, "s": {"s": 1}, "kg": {"kg": 1}, "1/s": {"s": -1},
    "m/s": {"m": 1, "s": -1}, "rad/s": {"rad": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2}, "rad/s2": {"rad": 1, "s": -2},
    "m/s/s2": {"m": 1, "s": -3}, "rad/s/s2": {"rad": 1, "s": -3},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.s": {"kg": 1, "m": 1, "s": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}, "s/m": {"s": 1, "m": -1},
}


class PortValues:
    """Values of declared ports, with validation against their bounds. Subclasses define
    `initialized` and may add checks that bounds cannot express in `check(port, x)`."""

    def __init__(self, ports):
        self.ports = tuple(ports)
        self.port = {p.name: p for p in self.ports}
        self.values: dict[str, float] = {p.name: p.start for p in self.ports}
        self.problems: dict[str, str] = {}
        self.refusal: str | None = None  # why the last refused `set` was refused

    @property
    def initialized(self) -> bool:
        raise TypeError(f"{type(self).__name__} must define `initialized`")

    def get(self, name: str) -> float:
        return self.values[name]

    def set(self, name: str, value) -> bool:
        """Set an input or parameter; returns whether the value was taken (else `refusal` says
        why). A bad value blocks the next step until a good one is set; setting an output or a
        parameter after initialisation is refused without blocking (nothing needs fixing)."""
        port = self.port.get(name)
        if port is None or port.causality == "output":
            self.refusal = f"{name!r} is not an input or parameter; outputs cannot be set"
            return False
        if port.causality == "parameter" and self.initialized:
            self.refusal = f"parameter {name!r} can only be set before initialisation (reset the FMU to change it)"
            return False
        else:
            try:
                x = float(value)
            except (TypeError, ValueError):
                x = None
            if x is None:
                problem = f"{name} = {value!r} was refused: not a number (allowed: {port.bounds_text()})"
            elif not math.isfinite(x):
                problem = f"{name} = {x} was refused: not finite (allowed: {port.bounds_text()})"
            elif not port.min <= x <= port.max:
                problem = f"{name} = {_number(x)} was refused: outside its range (allowed: {port.bounds_text()})"
            else:
                problem = self.check(port, x)
        if problem:
            self.problems[name] = self.refusal = problem
            return False
        self.problems.pop(name, None)
        self.values[name] = int(x) if port.kind == "integer" else x
        return True

    def check(self, port: Port, x: float) -> str | None:
        return None

    def step_refusals(self, t: float, h: float, now: float | None) -> list[str]:
        """Why a step from communication point t by h cannot run (empty: it can); `now` is the
        model's own time (None before initialisation)."""
        if not self.initialized or now is None:
            return ["do_step called before initialisation finished (call exit_initialization_mode first)"]
        if self.problems:
            return list(self.problems.values())
        if not (math.isfinite(h) and h > 0):
            return [f"communication step size {h} s must be finite and > 0"]
        if not math.isfinite(t) or abs(t - now) > 1e-9 * max(1.0, abs(t)):
            return [f"communication point {t} s does not continue from the FMU's time {now} s"]
        return []
