"""The sagittal hip strategy of Posture.fmu (flier_model/posture.py), on while `hip.gain` > 0.

The hip pitch joints become torque sources: their PD references follow the measured joint state
(the flier's stiff hip PD let go, one communication step behind), and their torque, total over
both hips, is

    tau_hip = tau_s + hip.kp * trunk_pitch_error + hip.kd * trunk_pitch_rate

(the trunk's world pitch against its nominal attitude: a low-gain PD that holds the trunk and
brings it back upright after a push; tau_s the strategy torque). Trigger: each loaded
sole's CoP along the heading, from the sole centre, a = -t_y / f_z (the flier's `<foot>.ty`,
`<foot>.fz`, platform axes turned into heading axes); its overshoot into the margin at the heel
o_back = margin - (L/2 + a), at the toes o_front = margin - (L/2 - a) (L the sole's length,
positive parts, the worst sole), counted only while the mass centre moves towards that edge
(a CoP at the toes while the body moves back is the ankles' doing, not a forward fall). The
demand

    tau_s = hip.gain * m g * (o_back - o_front),   bounded by +-hip.max,

is taken at once when it grows and falls back with the time constant `hip.release` (the
trunk then returns on the low-gain PD, so the reversing torque does not throw the CoP back to
the edge). Positive tau_s (heel side) extends both hips: a hip extension torque moves the
soles' CoP forward, away from the heels (measured through the FMUs: tests/test_hip_strategy.py;
the legs are driven forward about the ankles). The trunk's backward angular acceleration is
meant to add a forward ground shear (the centroidal moment pivot behind the CoP; Popovic,
Goswami & Herr 2005); on this model the legs' forward rotation takes part of it back, and that
part is not measured separately.

The ankles give up `hip.ankle` x tau_s of their lean-PD torque (the sole cannot take more; the
hips take over), bounded so that the CoP this moves stays behind the capture point
xi = x + xd / omega0 (omega0 = sqrt(g / h); Hof et al. 2005, J. Biomech. 38:1) when the body
falls backward, in front of it when it falls forward: a CoP on the near side of the capture
point does not stop the fall (without the bound a 180 N m push made the body fall).
"""
from __future__ import annotations

import math

import numpy as np

from flier_model.objects import rpy_to_matrix
from flier_model.spatial import GRAVITY

HIP_PITCH = (5, 11)   # the paper humanoid's hip pitch joints (right, left), 1-based

# [choice] see README "Posture.fmu": hip.gain 0 = the ankle-only controller, bit for bit
PARAMETERS = (
    ("hip.gain", "", "hip pitch torque per m g x the CoP's overshoot into the edge margin "
     "(0: no hip strategy; 4 tested)", 0.0),
    ("hip.margin", "m", "the strategy torque acts when a sole's CoP is nearer than this to its heel or toe edge", 0.03),
    ("hip.ankle", "", "ankle pitch torque (both ankles) the ankles give up per N m of hip strategy torque", 1.5),
    ("hip.max", "N.m", "bound of the hip strategy's torque (total over both hip pitch joints)", 100.0),
    ("hip.release", "s", "time constant with which the hip torque falls back once the demand drops", 0.1),
    ("hip.kp", "N.m/rad", "hip pitch torque (both joints) per rad of trunk pitch error (world): hold and return",
     1200.0),
    ("hip.kd", "N.m.s/rad", "hip pitch torque (both joints) per rad/s of trunk pitch rate (world)", 120.0),
)


class HipStrategy:
    """The law's one state (the strategy torque tau_s, N m) and its step."""

    def __init__(self):
        self.torque = 0.0

    def reset(self):
        self.torque = 0.0

    def get_state(self):
        return self.torque

    def set_state(self, state):
        self.torque = float(state)

    def step(self, v: dict, over: float, weight: float, trunk_err: float, trunk_rate: float, h: float,
             q_ref: np.ndarray, dq_ref: np.ndarray, tau: np.ndarray) -> None:
        """Advance tau_s by h s and write the hip pitch joints' references and torques into
        q_ref, dq_ref, tau (0-based arrays, modified)."""
        self.torque = advance(self.torque, demand(v["hip.gain"], weight, over, v["hip.max"]), h, v["hip.release"])
        total = self.torque + v["hip.kp"] * trunk_err + v["hip.kd"] * trunk_rate
        for j in HIP_PITCH:
            q_ref[j - 1], dq_ref[j - 1] = v[f"q[{j}]"], v[f"dq[{j}]"]
            tau[j - 1] += 0.5 * total


def cop_along_heading(values: dict, soles, to_heading: np.ndarray) -> list[tuple[float, float]]:
    """(CoP fore-aft from the sole centre along the heading (m), half the sole's length (m)) of
    every sole carrying load (f_z > 0)."""
    R_P = rpy_to_matrix(values["platform.roll"], values["platform.pitch"], values["platform.yaw"])
    out = []
    for sole in soles:
        fz = values[f"{sole.name}.fz"]
        if not fz > 1e-6:
            continue
        torque = to_heading @ (R_P @ np.array([values[f"{sole.name}.tx"], values[f"{sole.name}.ty"], 0.0]))
        out.append((-torque[1] / fz, 0.5 * sole.length))
    return out


def overshoot(cops: list[tuple[float, float]], margin: float) -> float:
    """o_back - o_front (m): how far the worst sole's CoP is into the margin at its heel (> 0)
    or at its toes (< 0)."""
    back = max((margin - (half + a) for a, half in cops), default=0.0)
    front = max((margin - (half - a) for a, half in cops), default=0.0)
    return max(back, 0.0) - max(front, 0.0)


def demand(gain: float, weight: float, over: float, bound: float) -> float:
    """The demanded total hip pitch torque, N m (module docstring)."""
    return float(np.clip(gain * weight * over, -bound, bound))


def advance(torque: float, target: float, h: float, release: float) -> float:
    """The hip torque after a step of h s: at once to a larger demand or one of the other sign,
    towards a smaller one (or none) with the time constant `release`."""
    if abs(target) >= abs(torque) or target * torque < 0.0:
        return target
    if release <= 0.0:
        return target
    return torque + (target - torque) * (1.0 - math.exp(-h / release))


def capture_point(offset: float, rate: float, height: float) -> float:
    """The capture point x + xd / omega0, omega0 = sqrt(g / h) (Hof et al. 2005, J. Biomech.
    38:1), of the mass centre's fore-aft offset from the support centre (m, heading axes)."""
    return offset + rate / math.sqrt(GRAVITY / height)


def capped_relief(relief: float, weight: float, xi: float, cop: float) -> float:
    """The ankle relief (N m; > 0 moves the CoP forward by relief / m g) bounded so that the CoP
    does not pass the capture point xi (m; cop the soles' CoP, both from the support centre):
    the CoP must stay behind the capture point to stop a backward fall (in front, a forward one)."""
    room = weight * (xi - cop)
    if relief > 0.0:
        return min(relief, max(room, 0.0))
    return max(relief, min(room, 0.0))
