"""Do a platform's inputs move consistently? Positions against the velocities held over a step.

The flier moves its support by the second-order hold of the 18 platform inputs (pose, twist,
acceleration) from each communication point, so a platform that outputs positions without
their derivatives (velocities and accelerations left at 0) is a wall that teleports: every
step is accepted, and contact forces and energies are wrong. Between two communication points
t0 and t1 = t0 + h, each quantity's increment must agree with the trapezoid of its derivative:

    p1 - p0 ~ h (v0 + v1) / 2,   log(R1 R0^T) ~ h (w0 + w1) / 2,
    v1 - v0 ~ h (a0 + a1) / 2,   w1 - w0 ~ h (alpha0 + alpha1) / 2.

The trapezoid's own error is h^3/12 times the third derivative: for a sinusoid of angular
frequency omega that is at most about omega h / 6 of the scale used below (a tenth at
omega h = 0.6, a period of ten steps), so a mismatch above a quarter of the scale is not the
sampling: the derivative is missing or wrong.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from .objects import rpy_to_matrix
from .ports import PLATFORM_SIGNALS

MISMATCH = 0.25   # the largest mismatch, as a fraction of the increment's scale, taken as sampling
FLOOR = 1e-9      # m, rad, m/s or rad/s: increments below this are round-off

# (what moves, its derivative, the input names of each): the pairs checked
PAIRS = (("position", "velocity", ("x", "y", "z"), ("vx", "vy", "vz")),
         ("orientation", "angular velocity", ("roll", "pitch", "yaw"), ("wx", "wy", "wz")),
         ("velocity", "acceleration", ("vx", "vy", "vz"), ("ax", "ay", "az")),
         ("angular velocity", "angular acceleration", ("wx", "wy", "wz"), ("alphax", "alphay", "alphaz")))


RATES = tuple(f"platform.{n}" for _, _, _, rate_names in PAIRS for n in rate_names)  # the derivatives checked


def _vector(signals: dict, names) -> np.ndarray:
    return np.array([signals[f"platform.{n}"] for n in names], dtype=float)


def inconsistencies(before: dict, after: dict, h: float) -> list[str]:
    """The pairs whose increment over h disagrees with the held derivative, as messages naming
    the inputs; `before` and `after` map the platform input names to their values."""
    out = []
    for what, rate, names, rate_names in PAIRS:
        r0, r1 = _vector(before, rate_names), _vector(after, rate_names)
        if what == "orientation":
            R0, R1 = rpy_to_matrix(*_vector(before, names)), rpy_to_matrix(*_vector(after, names))
            increment = pin.log3(R1 @ R0.T)  # world axes, as w
        else:
            increment = _vector(after, names) - _vector(before, names)
        held = 0.5 * h * (r0 + r1)
        mismatch = float(np.linalg.norm(increment - held))
        scale = float(np.linalg.norm(increment)) + 0.5 * h * (float(np.linalg.norm(r0)) + float(np.linalg.norm(r1)))
        if mismatch > FLOOR and mismatch > MISMATCH * scale:
            inputs = ", ".join(f"platform.{n}" for n in names)
            rates = ", ".join(f"platform.{n}" for n in rate_names)
            out.append(f"the platform's {what} ({inputs}) changed by {np.linalg.norm(increment):.3g} over the step of "
                       f"{h:g} s but its {rate} ({rates}) held over it gives {np.linalg.norm(held):.3g}: the inputs "
                       f"disagree (does the platform output its {what} without its {rate}?); the flier moves its "
                       f"support with the {rate}s and accelerations, so its contact forces are wrong. Give the "
                       f"platform's {rate} consistently")
    return out


class PlatformConsistency:
    """Checks each step's platform inputs against the previous step's; each pair is reported
    once per run (`check` returns only what is new)."""

    def __init__(self):
        self.previous: tuple[float, dict] | None = None
        self.reported: set[str] = set()

    def check(self, t: float, values: dict) -> list[str]:
        signals = {name: values[name] for name in PLATFORM_SIGNALS}
        previous, self.previous = self.previous, (t, signals)
        if previous is None or not t > previous[0]:
            return []
        if signals == previous[1] and not any(signals[n] for n in RATES):  # a still platform: nothing moved
            return []
        new = []
        for message in inconsistencies(previous[1], signals, t - previous[0]):
            key = message.split(")", 1)[0]
            if key not in self.reported:
                self.reported.add(key)
                new.append(message)
        return new
