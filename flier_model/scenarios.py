"""Named scenarios: the paper's demonstration (Sec. 7) and a few small ones.

Each scenario builds (model, object, initial state, settings, stop condition) from data in one
place, so the CLI, the tests and the FMU reference results run exactly the same case.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import pinocchio as pin

from .model import FlierModel
from .models import bioloid, named, paper_humanoid
from .models.paper_humanoid import (
    DEMO_DROP_HEIGHT,
    DEMO_END_TIME,
    DEMO_FALL_END_TIME,
    DEMO_POSTURE,
    DEMO_SUPPORT_MARGIN,
)
from .objects import ContactObject
from .results import RunResult, run_and_record
from .simulator import JointReference, Settings, Simulator, place_on_object, support_under_sole
from .soft_contact import SoftContact


@dataclass
class Scenario:
    name: str
    model: FlierModel
    obj: ContactObject
    q: np.ndarray
    v: np.ndarray
    t_end: float
    description: str
    stop: Callable | None = None
    stop_description: str = ""
    reference: JointReference | None = None
    extra: Callable | None = None  # (model, data, ev) -> {name: value}, more output columns
    soft: SoftContact | None = None  # the soft contact of every body part (None: the rigid soles only)

    def simulator(self, settings: Settings = Settings()) -> Simulator:
        return Simulator(self.model, self.obj, self.q, self.v, settings=settings, reference=self.reference,
                         soft=self.soft)

    def run(self, *, dt: float = 1e-3, t_end: float | None = None, progress: bool | None = None) -> RunResult:
        result = run_and_record(self.simulator(), self.t_end if t_end is None else t_end, dt=dt,
                                progress=progress, stop=self.stop, extra=self.extra)
        result.meta = {"scenario": self.name, "model": self.model.name, "object_still": self.obj.motion.is_still(),
                       "soles": [s.name for s in self.model.soles], "stop": self.stop_description}
        return result


def paper_drop() -> Scenario:
    """Sec. 7: the humanoid falls from 0.1034 m onto a support under its right foot, holding
    its initial posture with the PD control (22) and Table 3 gains."""
    model = paper_humanoid(q_reference=DEMO_POSTURE)
    ground = ContactObject.ground()
    q, v = place_on_object(model, ground, height=DEMO_DROP_HEIGHT, level_sole="right_foot")
    obj = ContactObject(ground.motion, support_under_sole(model, q, ground, "right_foot", margin=DEMO_SUPPORT_MARGIN))
    fallen = 0.5 * (q[2] - DEMO_DROP_HEIGHT)

    def stop(ev):  # the torso mass centre is down to half its standing height
        return ev.q[2] - fallen

    return Scenario("paper-drop", model, obj, q, v, DEMO_END_TIME, paper_drop.__doc__, stop,
                    f"the torso mass centre falls below {fallen:.3f} m (the body has fallen), or t = "
                    f"{DEMO_END_TIME} s, or the no-slip sole cannot go on")


def paper_fall() -> Scenario:
    """Sec. 7 run on past its end: the same drop with soft contact for every body part on the
    support's plane (soft_contact.py: the soles' corner spheres where the rigid sole cannot
    stand, and a sole whose rigid contact cannot go on turned compliant), until the humanoid
    lies at rest. Its log is paper-drop's until a sphere first touches (1.138 s)."""
    drop = paper_drop()
    return replace(drop, name="paper-fall", t_end=DEMO_FALL_END_TIME, description=paper_fall.__doc__, stop=None,
                   stop_description=f"t = {DEMO_FALL_END_TIME} s", soft=SoftContact.of_model(drop.model))


def bioloid_stand() -> Scenario:
    """The Bioloid standing in double support on still ground, holding its stance."""
    model = bioloid()
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.0)
    return Scenario("bioloid-stand", model, obj, q, v, 1.0, bioloid_stand.__doc__)


SQUAT_DEPTH = 0.8    # rad of knee flexion added at the bottom of the squat [choice]
SQUAT_PERIOD = 2.0   # s, down and up again
SQUAT_PATTERN = np.tile([0.0, -0.5, 1.0, -0.5, 0.0], 2)  # hip, knee, ankle pitch: soles stay flat


def bioloid_squat() -> Scenario:
    """The second paper's experiment: the Bioloid squats down and stands up in double support
    (both soles flat, m = 6 + 6), its PD servos tracking smooth joint references
    q_ref(t) = stance + depth (1 - cos(2 pi t / T)) / 2 x pattern, with their rates."""
    model = bioloid()
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.0)
    stance = model.q_reference
    w = 2 * np.pi / SQUAT_PERIOD
    reference = JointReference(lambda t: stance + SQUAT_DEPTH * 0.5 * (1 - np.cos(w * t)) * SQUAT_PATTERN,
                               lambda t: SQUAT_DEPTH * 0.5 * w * np.sin(w * t) * SQUAT_PATTERN,
                               np.zeros(model.n))
    hips = [model.pin_model.getJointId(f"{s}_hip_roll") for s in ("right", "left")]
    start = {}

    def hip_midpoint(model_, data, ev):
        pin.forwardKinematics(model_.pin_model, data, ev.q)
        mid = 0.5 * (data.oMi[hips[0]].translation + data.oMi[hips[1]].translation)
        start.setdefault("p", mid.copy())
        d = mid - start["p"]
        return {"hip_mid.dx": float(d[0]), "hip_mid.dy": float(d[1]), "hip_mid.dz": float(d[2])}

    return Scenario("bioloid-squat", model, obj, q, v, SQUAT_PERIOD, bioloid_squat.__doc__,
                    reference=reference, extra=hip_midpoint)


SCENARIOS = {"paper-drop": paper_drop, "paper-fall": paper_fall,
             "bioloid-stand": bioloid_stand, "bioloid-squat": bioloid_squat}


def scenario(name: str) -> Scenario:
    """A named scenario (see SCENARIOS)."""
    return named(SCENARIOS, name, "scenario")
