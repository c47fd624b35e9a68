"""A posture controller for the standing paper humanoid, FMI-free (its FMU is fmu_src/Posture.py).

It reads the flier's outputs (joint angles, torso pose and rates, mass centre, sole contacts)
and the platform's motion, and writes the flier's PD references `q_ref`, `dq_ref` and
feed-forward torques `tau_ff` (the flier's joint law is tau = k (q_ref - q) + b (dq_ref - dq) +
tau_ff). It holds the body upright the way people stand on a moving floor [choice, sources in
README "Posture.fmu: a posture controller"]:

- Gravity-aligned posture (feed-forward from the deck's tilt, gain `tilt.gain`): the references
  turn the feet with the deck and keep legs and trunk at their nominal attitude in the world.
  Deck pitch theta (about the heading's y): ankle pitch + theta. Deck roll phi (about the
  heading's x): the legs and pelvis form a parallelogram on the tilted deck, so ankle roll
  + phi, hip roll - phi (the legs stay vertical, the pelvis parallel to the deck) and waist roll
  + phi (the trunk vertical: the trunk is the waist joints' parent). `dq_ref` is the rate of
  these offsets.
- Ankle strategy (sagittal) and hip load/unload strategy (frontal), an inverted-pendulum PD on
  the mass centre's lean over the support centre (Winter 1995; Peterka 2002): with e the
  horizontal offset of the mass centre from the centre of the touching soles (heading axes),
  e0 that offset at initialisation (the stance to hold: the nominal posture's) and h the mass
  centre's height above the soles, the lean angle is (e - e0) / h. Sagittal: the ankle pitch
  torque `ankle.kp` lean + `ankle.kd` lean rate, shared by the touching soles. Frontal: the same PD
  drives the legs' parallelogram mode (ankle roll + psi, hip roll - psi), half on each joint.
  An integral on the references (`ankle.ki`, 1/s: the lean reference moves at ki x lean,
  bounded by `lean.max`) removes the offset the PD joints leave under gravity, so at rest the
  mass centre is back where it stood over the soles.
- Trunk: a PD on the torso's attitude in the world (`trunk.kp`, `trunk.kd`) through the waist
  joints, towards the nominal posture's trunk attitude over level soles.
- Sagittal hip strategy (flier_model/hip_strategy.py; Horak & Nashner 1986, Kuo & Zajac 1993), on
  while `hip.gain` > 0 (default 0: then not one operation of it runs, the law above to the bit):
  the hip pitch joints become torque sources, a low-gain PD on the trunk's world pitch plus a
  hip extension (flexion) torque while a sole's CoP is within `hip.margin` of its heel (toe) edge
  and the mass centre moves towards it; the ankles give up part of their lean-PD torque to it,
  as far as the CoP stays beyond the capture point.

In the stance at sea (flier_model/balance.py: the legs splayed, the feet turned out) both leans
are resolved on each leg's six joints: the references are the exact inverse kinematics of the
pelvis leaned over the soles (`leg_lean.pelvis_pose`: a rigid turn about the ankles sagittally, the
four-bar of legs and pelvis frontally), so the two legs' references close the chain through the
deck at any lean; the frontal torque is the minimum-norm joint torques of the four-bar's first
order (`leg_lean.nominal_lean`) and the sagittal ankle torque goes on the turned ankle's pitch and
roll joints, so that a lean neither twists nor rolls the soles.

With every gain 0 the outputs are the nominal references (`q_nominal`, 0, 0) exactly, so the
coupled run is the flier's own PD posture hold. Frames: world z up; the heading is the mean
direction of the soles' x axes projected on the horizontal.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from flier_model import balance, hip_strategy
from flier_model.leg_lean import (
    IK_ITERATIONS,
    IK_TOLERANCE,
    LEGS,
    TURN_TOLERANCE,
    WAIST_PITCH,
    WAIST_ROLL,
    leaned_legs,
    nominal_lean,
    static_torques,
)
from flier_model.models import paper_humanoid
from flier_model.models.human import human_model
from flier_model.models.paper_humanoid import STAND_POSTURE
from flier_model.objects import rpy_to_matrix
from flier_model.ports import PLATFORM_SIGNALS, PLATFORM_UNITS, Port, PortValues
from flier_model.spatial import cross

# m: xcom.margin where no sole touches or the body lies (no XcoM then: xcom.* the mass centre)
NO_SUPPORT_MARGIN = -1.0
ALIGN_STEP = 1e-6   # rad: the difference that gives the alignment's Jacobian (_placed_alignment's Gauss-Newton)
MIN_HEIGHT = 0.05   # m: below this the mass centre is not over the soles in any stance (lean undefined)
LEVEL = rpy_to_matrix(0.0, 0.0, 0.0)   # a level deck's rotation, as rpy_to_matrix gives it (world axes)
LEVEL.setflags(write=False)

# Defaults [choice]: the lean PD at about the body's critical stiffness m g h (70.5 kg x 9.81 x
# 0.93 m = 640 N m/rad) and damping for a well-damped pendulum (zeta ~ 0.7 with its inertia
# about the ankles, 65 kg m^2); the integral settles the lean in about 1 / ki = 1 s; the trunk
# PD like the waist's stiffened PD. See README for the measured behaviour.
GAINS = (
    ("tilt.gain", "", "fraction of the deck's tilt the references follow (1: the body stays gravity-aligned)", 1.0),
    ("ankle.kp", "N.m/rad", "ankle torque per rad of the mass centre's lean over the support centre", 600.0),
    ("ankle.kd", "N.m.s/rad", "ankle torque per rad/s of the lean rate", 600.0),
    ("ankle.ki", "1/s", "rate of the lean reference per rad of lean (integral action)", 1.0),
    ("trunk.kp", "N.m/rad", "waist torque per rad of trunk attitude error (world)", 300.0),
    ("trunk.kd", "N.m.s/rad", "waist torque per rad/s of trunk angular velocity (world)", 30.0),
)
# The paper humanoid's m g h (N m/rad) for which GAINS were tuned: 70.53 kg, 9.81 m/s^2, its mass
# centre 0.925 m above the soles in the "stand" posture (balance.scaled_gains scales from it)
REFERENCE_MGH = 640.0
# The body the controller's kinematics are of: the paper humanoid (body.stature 0) or a person of
# de Leva's tables (flier_model/models/human.py; the same joints and soles)
BODY = (
    ("body.stature", "m", "stature of the person of de Leva's tables (sole to vertex); 0: the paper humanoid",
     0.0, 0.0, 2.3),
    ("body.mass", "kg", "body mass of that person (used when body.stature > 0)", 80.0, 20.0, 250.0),
)
# [choice] Leaning into the gravito-inertial vertical (off at giv.gain 0, the default: then the
# law is the one above to the bit): the lean target moves by h G_xy / -G_z (heading axes), the
# mass centre over the CoP it stood over, along g - a of the deck point under it; the lean
# references follow that angle, bounded by giv.max, through a first-order low-pass of time
# constant giv.tau [choice, 0.5 s]: the body leans into the sustained gravito-inertial vertical,
# not into each jolt (a step of the deck's angular acceleration moves G at the mass centre at
# once, and a lean reference that steps with it kicks the soles off their edges).
GIV = (
    ("giv.gain", "", "fraction of the gravito-inertial lean the target and references follow (0: off)", 0.0, 0.0, 1.0),
    ("giv.max", "rad", "bound of the gravito-inertial lean", 0.35, 0.0, 1.0),
    ("giv.tau", "s", "time constant of the low-pass the gravito-inertial lean follows (0: at once)", 0.5, 0.0, 10.0),
    ("tilt.tau", "s", "time constant of the low-pass the references' tilt alignment follows, from the placed "
     "posture (0: at once)", 0.0, 0.0, 10.0),
    ("lean.frontal_max", "rad", "bound of the splayed legs' frontal lean reference (the deck's roll followed, the "
     "integral and the gravito-inertial lean together)", 0.3, 0.0, 1.0),
)
# [choice] lean.frontal_max 0.3 rad: the splayed legs' four-bar (leg_lean.pelvis_pose) stops closing
# at a frontal lean of 0.38 rad for the 1.60 m woman of the people sweep (0.41 for a 1.80 m man,
# 0.43 for the 1.90 m one), and its joints are far from a person's before that (at 0.3 rad the
# loaded hip rolls 63 deg); the controlled man loses full contact on a deck rolled to a slope of
# 0.289 (docs/operability-people.md), and sea state 6 in beam seas rolls the deck to 0.37 rad.
# The feet-together humanoid has no four-bar and no bound.
# [choice] tilt.tau > 0 (the study's 0.5 s): a person placed square to a tilted deck (a fresh
# start on a moving ship) is not kicked towards the gravity-aligned posture by a step of every
# reference or reference rate; the alignment follows the deck's tilt through two first-order
# stages of tilt.tau / 2 from the alignment the person was placed in (zero for the nominal
# posture; the study places people aligned: aligned_posture).


def deck_tilt(normal) -> tuple[float, float]:
    """(roll, pitch) of a deck whose unit normal is `normal` in heading axes: roll about the
    heading's x (left side up > 0), pitch about its y (toes down > 0)."""
    return math.atan2(-normal[1], normal[2]), math.atan2(normal[0], normal[2])


def aligned_posture(parameters: dict, roll: float, pitch: float) -> list[float]:
    """The joints (n, rad) the controller with these parameter values (q_nominal, body.*,
    tilt.gain, ...) holds on a deck tilted by roll and pitch (rad, about the heading's x and y)
    with every lean zero. A person placed in them on such a deck starts aligned with gravity,
    and the controller, reading the alignment back at initialisation, holds it: a fresh start on
    a tilted deck without the alignment's motion at its start."""
    controller = PostureController()
    for name, value in parameters.items():
        array = isinstance(value, (list, tuple))   # q_nominal as a case gives it
        values = {f"{name}[{i}]": x for i, x in enumerate(value, 1)} if array else {name: value}
        for key, x in values.items():
            if not controller.set(key, x):
                raise ValueError(f"Posture.fmu parameter: {controller.refusal}")
    controller._set_body()
    controller._turn = controller._nominal_sole_turns()
    controller._lean_joints, controller._pelvis_motion = controller._nominal_lean()
    return [float(x) for x in controller._aligned(np.array([roll, pitch]))]


def _turned(c: float, s: float):
    """add(target, roll_joint, pitch_joint, about_x, about_y): adds a rotation (or torque) about the
    heading's x and y to a leg's roll and pitch joints turned by the angle of cosine c, sine s."""
    def add(target, roll_joint, pitch_joint, about_x, about_y):
        target[roll_joint] += about_x * c + about_y * s
        target[pitch_joint] += -about_x * s + about_y * c
    return add


class PostureController(PortValues):
    """The posture controller's ports and law (module docstring), stepped between
    communication points like the other co-simulation cores.

    Inputs are read at the start of a step; the outputs it writes are the references for the
    next step (a sampled controller with one communication step of delay, as Jacobi stepping
    gives), and at initialisation those for the first step.
    """

    def __init__(self):
        self.model = paper_humanoid()
        self._data = self.model.pin_model.createData()
        n = self.model.n
        j = range(1, n + 1)
        soles = [s.name for s in self.model.soles]
        ports = [Port(f"q_nominal[{i}]", "real", "parameter", "rad", f"nominal (level-ground) reference of joint {i}",
                      float(STAND_POSTURE[i - 1])) for i in j]
        ports += [Port(name, "real", "parameter", unit, text, start, min=0.0) for name, unit, text, start in GAINS]
        ports += [Port(name, "real", "parameter", unit, text, start, min=0.0)
                  for name, unit, text, start in hip_strategy.PARAMETERS]
        ports += [Port("lean.max", "real", "parameter", "rad", "bound of the integral's lean reference (anti-windup)",
                       0.2, min=0.0, max=1.0)]
        ports += [Port(name, "real", "parameter", unit, text, start, min=lo, max=hi)
                  for name, unit, text, start, lo, hi in BODY + GIV]
        ports += [Port("body.sex", "integer", "parameter", "",
                       "sex of that person: 0 male, 1 female (de Leva's tables)", 0, min=0, max=1)]
        ports += [Port(name, "real", "input", unit, "platform frame motion, world axes")
                  for name, unit in zip(PLATFORM_SIGNALS, PLATFORM_UNITS)]
        ports += [Port(f"q[{i}]", "real", "input", "rad", f"angle of joint {i} (the flier's output)",
                       float(STAND_POSTURE[i - 1]))
                  for i in j]
        for name, unit in (("x", "m"), ("y", "m"), ("z", "m"), ("roll", "rad"), ("pitch", "rad"), ("yaw", "rad"),
                           ("wx", "rad/s"), ("wy", "rad/s"), ("wz", "rad/s")):
            ports.append(Port(f"base.{name}", "real", "input", unit, "torso mass centre, orientation (Z-Y-X) and "
                              "angular velocity, world (the flier's output)"))
        for name, unit in (("x", "m"), ("y", "m"), ("z", "m"), ("vx", "m/s"), ("vy", "m/s"), ("vz", "m/s")):
            ports.append(Port(f"com.{name}", "real", "input", unit,
                              "whole-body mass centre, world (the flier's output)"))
        ports += [Port(f"{s}.contact", "integer", "input", "", "0 none, 1 full, 2 edge, 3 corner (the flier's output)",
                       1, min=0, max=3) for s in soles]
        ports += [Port(f"dq[{i}]", "real", "input", "rad/s", f"rate of joint {i} (the flier's output)") for i in j]
        ports += [Port(f"{s}.{c}", "real", "input", unit, "reaction on the foot at the sole centre, platform axes "
                       "(the flier's output; the hip strategy's trigger)") for s in soles
                  for c, unit in (("fz", "N"), ("tx", "N.m"), ("ty", "N.m"))]
        ports += [Port(f"q_ref[{i}]", "real", "output", "rad", f"PD reference of joint {i}") for i in j]
        ports += [Port(f"dq_ref[{i}]", "real", "output", "rad/s", f"PD reference rate of joint {i}") for i in j]
        ports += [Port(f"tau_ff[{i}]", "real", "output", "N.m", f"feed-forward torque of joint {i}") for i in j]
        ports += [Port("lean.x", "real", "output", "rad", "lean of the mass centre over the support centre, forward"),
                  Port("lean.y", "real", "output", "rad",
                       "lean of the mass centre over the support centre, to the left"),
                  Port("offset.x", "real", "output", "m", "mass centre ahead of the support centre (heading axes)"),
                  Port("offset.y", "real", "output", "m", "mass centre left of the support centre (heading axes)"),
                  Port("tilt.pitch", "real", "output", "rad", "deck pitch about the heading's y axis (toes down > 0)"),
                  Port("tilt.roll", "real", "output", "rad", "deck roll about the heading's x axis (left side up > 0)"),
                  Port("hip.overshoot", "real", "output", "m", "the worst sole's CoP into the edge margin: > 0 heel, "
                       "< 0 toes, 0 while the mass centre moves away from that edge"),
                  Port("hip.torque", "real", "output", "N.m",
                       "the hip strategy's torque tau_s, both joints (> 0 extends; without the trunk PD added to it)"),
                  Port("xcom.x", "real", "output", "m",
                       "extrapolated mass centre along the gravito-inertial vertical, deck "
                       "axes from the deck frame's origin (flier_model/balance.py)"),
                  Port("xcom.y", "real", "output", "m", "the same, deck y"),
                  Port("xcom.margin", "real", "output", "m",
                       "distance of the XcoM inside the touching soles' convex hull "
                       "(< 0 outside: a step or a handhold is needed)")]
        super().__init__(ports)
        # the joints' port names, formatted once (the law reads and writes 90 of them a step)
        self._joint_names = {prefix: tuple(f"{prefix}[{i}]" for i in j)
                             for prefix in ("q", "q_nominal", "q_ref", "dq_ref", "tau_ff")}
        self.t: float | None = None
        self.integral = np.zeros(2)   # lean references (sagittal, frontal), rad
        self.hip = hip_strategy.HipStrategy()
        self._weight = hip_strategy.GRAVITY * pin.computeTotalMass(self.model.pin_model)   # N, m g
        self._trunk_target = np.zeros(2)
        self._target = np.zeros(2)    # m: the mass centre's offset over the support to hold (heading axes)
        self._giv = np.zeros(2)   # rad: the filtered gravito-inertial lean (forward, left)
        self._tilt = np.zeros((2, 2))  # rad: the two stages of the filtered deck tilt (roll, pitch; tilt.tau > 0)
        self._turn = np.zeros(len(LEGS))   # rad: each sole's x axis from the heading (toe-out), nominal posture
        self._lean_joints = [None] * len(LEGS)   # per leg: (sagittal, frontal) joint increments per rad, or None
        self._pelvis_motion = None   # splayed legs: the nominal geometry (leg_lean.nominal_lean), else None

    @property
    def initialized(self) -> bool:
        return self.t is not None

    def _vector(self, prefix: str) -> np.ndarray:
        return np.array([self.values[name] for name in self._joint_names[prefix]])

    # -- stepping --------------------------------------------------------------------------
    def initialize(self, t0: float) -> list[str]:
        if self.problems:
            return list(self.problems.values())
        self._set_body()
        self._trunk_target = self._nominal_trunk_attitude()
        self._turn = self._nominal_sole_turns()
        self._lean_joints, self._pelvis_motion = self._nominal_lean()
        self._target = np.zeros(2)                  # measure() reads the lean against it
        self._target = self.measure()["offset"]     # the stance to hold: where it stands now
        self._giv = np.zeros(2)   # the lean starts upright, as the person is placed, and leans in over giv.tau
        # the alignment to a tilted deck starts from the one the person was placed in (none for the
        # nominal posture) and follows the deck's tilt over tilt.tau
        self._tilt = np.tile(self._placed_alignment(), (2, 1))
        self.t = t0
        self.integral = np.zeros(2)
        self.hip.reset()
        self._write(self.law(0.0))
        return []

    def step(self, t: float, h: float) -> list[str]:
        refusals = self.step_refusals(t, h, self.t)
        if refusals:
            return refusals
        out = self.law(h)
        self.t = t + h
        self._write(out)
        return []

    def get_state(self):
        return {"values": dict(self.values), "problems": dict(self.problems), "t": self.t,
                "integral": self.integral.copy(), "trunk": self._trunk_target.copy(), "target": self._target.copy(),
                "turn": self._turn.copy(), "giv": self._giv.copy(), "tilt": self._tilt.copy(),
                "lean_joints": [None if c is None else tuple(x.copy() for x in c) for c in self._lean_joints],
                "pelvis_motion": None if self._pelvis_motion is None else
                {k: x.copy() for k, x in self._pelvis_motion.items()},
                "hip": self.hip.get_state()}

    def set_state(self, state):
        self.values, self.problems, self.t = dict(state["values"]), dict(state["problems"]), state["t"]
        self.integral, self._trunk_target = np.array(state["integral"]), np.array(state["trunk"])
        self._target = np.array(state["target"])
        self._turn = np.array(state["turn"])
        self._giv = np.array(state["giv"])
        self._tilt = np.array(state["tilt"])
        self._lean_joints = [None if c is None else tuple(np.array(x) for x in c) for c in state["lean_joints"]]
        motion = state["pelvis_motion"]
        self._pelvis_motion = None if motion is None else {k: np.array(x) for k, x in motion.items()}
        self.hip.set_state(state["hip"])

    def _write(self, out: dict) -> None:
        self.values.update(out)

    def _set_body(self) -> None:
        """The kinematic model of the body the parameters name (the paper humanoid at stature 0)."""
        stature = self.values["body.stature"]
        if stature > 0.0:
            sex = ("male", "female")[int(self.values["body.sex"])]
            zeros = (0.0,) * self.model.n   # kinematics only: no holding gains to compute
            self.model = human_model(stature, self.values["body.mass"], sex, k=zeros, b=zeros)
        else:
            self.model = paper_humanoid()
        self._data = self.model.pin_model.createData()
        self._weight = hip_strategy.GRAVITY * pin.computeTotalMass(self.model.pin_model)

    # -- the law ---------------------------------------------------------------------------
    def measure(self) -> dict:
        """What the law reads, from the inputs: support centre and heading from the soles'
        forward kinematics, the mass centre's offset and lean over the support (heading axes),
        the deck's tilt and tilt rate in heading axes."""
        v = self.values
        model, data = self.model, self._data
        pm = model.pin_model
        R_torso = rpy_to_matrix(v["base.roll"], v["base.pitch"], v["base.yaw"])
        p_torso = np.array([v["base.x"], v["base.y"], v["base.z"]])
        lever = pm.inertias[1].lever   # the torso joint frame from its mass centre (the flier's base.*)
        q = np.concatenate([p_torso - R_torso @ lever, pin.Quaternion(R_torso).coeffs(), self._vector("q")])
        pin.framesForwardKinematics(pm, data, q)
        touching = [i for i, s in enumerate(model.soles) if int(v[f"{s.name}.contact"]) != 0]
        used = touching or list(range(len(model.soles)))
        frames = [data.oMf[model.sole_frame_ids[i]] for i in used]
        s = np.mean([f.translation for f in frames], axis=0)
        fwd = np.sum([f.rotation[:, 0] for f in frames], axis=0)
        heading = math.atan2(fwd[1], fwd[0])
        c, s_h = math.cos(heading), math.sin(heading)
        to_heading = np.array([[c, s_h, 0.0], [-s_h, c, 0.0], [0.0, 0.0, 1.0]])   # world -> heading axes
        # the support point moves with the platform (no-slip soles): v_P + w_P x (s - p_P)
        p_P = np.array([v["platform.x"], v["platform.y"], v["platform.z"]])
        v_P = np.array([v["platform.vx"], v["platform.vy"], v["platform.vz"]])
        w_P = np.array([v["platform.wx"], v["platform.wy"], v["platform.wz"]])
        v_s = v_P + cross(w_P, s - p_P)
        com = np.array([v["com.x"], v["com.y"], v["com.z"]])
        vcom = np.array([v["com.vx"], v["com.vy"], v["com.vz"]])
        e = to_heading @ (com - s)
        de = to_heading @ (vcom - v_s)
        height = max(e[2], MIN_HEIGHT)
        # the deck's rotation, computed once for the balance functions below (each would compute it again)
        R_deck = rpy_to_matrix(v["platform.roll"], v["platform.pitch"], v["platform.yaw"])
        n_deck = to_heading @ R_deck[:, 2]
        w_h = to_heading @ w_P
        w_trunk = to_heading @ np.array([v["base.wx"], v["base.wy"], v["base.wz"]])
        trunk = to_heading @ R_torso
        platform = {k: v[k] for k in PLATFORM_SIGNALS}
        xcom = balance.extrapolated_com(com, vcom, platform, rotation=R_deck)
        if xcom is None or not touching:   # lying, or no sole on the deck: no support to be inside
            xcom_xy = balance.deck_relative(com, vcom, platform, rotation=R_deck)[0][:2] if xcom is None else xcom[0]
            margin = NO_SUPPORT_MARGIN
        else:
            corners = balance.sole_corners_in_deck(model, data, q, platform, touching, rotation=R_deck)
            xcom_xy, margin = xcom[0], balance.support_margin(xcom[0], corners)
        _, _, G = balance.deck_relative(com, vcom, platform, rotation=LEVEL)   # world axes
        giv_shift = (to_heading @ G)[:2] * height / max(-G[2], 1e-9)   # CoP from the mass centre along G
        return {
            "offset": e[:2], "lean": (e[:2] - self._target) / height, "lean_rate": de[:2] / height,
            "touching": len(touching),
            **dict(zip(("tilt_roll", "tilt_pitch"), deck_tilt(n_deck))),
            "tilt_rate": w_h[:2],   # about the heading's x (roll) and y (pitch)
            # trunk attitude in heading axes: roll about x, pitch about y (small-angle readings of R)
            "trunk": np.array([math.atan2(trunk[2, 1], trunk[2, 2]), math.atan2(-trunk[2, 0], trunk[2, 2])]),
            "trunk_rate": w_trunk[:2], "to_heading": to_heading, "height": height,
            "xcom": xcom_xy, "xcom_margin": margin, "giv_shift": -giv_shift,
            "touching_soles": touching, "sole_rotation": (used[0], frames[0].rotation.copy()),
        }

    def law(self, h: float) -> dict[str, float]:
        """The outputs for the next step; advances the integral by h (s) with the lean now."""
        v = self.values
        n = self.model.n
        m = self.measure()
        q_ref, dq_ref, tau = self._vector("q_nominal"), np.zeros(n), np.zeros(n)
        g = v["tilt.gain"]
        kp, kd, ki = v["ankle.kp"], v["ankle.kd"], v["ankle.ki"]
        lean_x, lean_y = m["lean"]
        rate_x, rate_y = m["lean_rate"]
        giv_lean = np.zeros(2)   # rad: the lean into the gravito-inertial vertical (forward, left)
        if v["giv.gain"] > 0.0:   # off: not one operation added
            target = np.clip(v["giv.gain"] * m["giv_shift"] / m["height"], -v["giv.max"], v["giv.max"])
            if v["giv.tau"] == 0.0:
                self._giv = target
            else:   # implicit Euler of tau dx/dt = target - x: stable for any step
                self._giv = self._giv + (h / (v["giv.tau"] + h)) * (target - self._giv)
            giv_lean = self._giv
            lean_x, lean_y = m["lean"] - giv_lean
        # integral: the lean references (sagittal: + ankle pitch leans the body back; frontal:
        # + psi leans the legs to the left), each bounded by lean.max
        bound = v["lean.max"]
        rate_int = np.array([ki * lean_x, -ki * lean_y])
        self.integral = np.clip(self.integral + h * rate_int, -bound, bound)
        rate_int = np.where(np.abs(self.integral) < bound, rate_int, 0.0)
        tilt = np.array([m["tilt_roll"], m["tilt_pitch"]])
        tilt_rate = m["tilt_rate"]   # about the heading's x (roll) and y (pitch)
        trunk_target = self._trunk_target
        if v["tilt.tau"] > 0.0:   # off: the measured tilt, not one operation added
            # two first-order stages of tilt.tau / 2 (implicit Euler): the filtered tilt starts at the
            # placed alignment with zero rate, so the references' rates do not step at a fresh start either
            half = 0.5 * v["tilt.tau"]
            self._tilt[0] += (h / (half + h)) * (tilt - self._tilt[0])
            self._tilt[1] += (h / (half + h)) * (self._tilt[0] - self._tilt[1])
            # the trunk is held square to the deck by the part of its tilt not yet followed, as the
            # references hold the legs, so that a fresh start on a tilted deck does not kick the trunk
            trunk_target = trunk_target + (tilt - self._tilt[1])
            tilt, tilt_rate = self._tilt[1], (self._tilt[0] - self._tilt[1]) / half
        pitch_ref = g * tilt[1] + self.integral[0] - giv_lean[0]
        roll_ref = g * tilt[0] + self.integral[1] + giv_lean[1]
        pitch_rate = g * tilt_rate[1] + rate_int[0]
        roll_rate = g * tilt_rate[0] + rate_int[1]
        roll_ref, roll_rate = self._frontal_bound(roll_ref, roll_rate)
        # lean PD: sagittal ankle torque (positive ankle pitch torque pushes the body back);
        # frontal parallelogram-mode torque
        ankle_x = kp * lean_x + kd * rate_x
        over = 0.0
        if v["hip.gain"] > 0.0:   # off: not one operation added, so gain 0 is the ankle-only law to the bit
            cops = hip_strategy.cop_along_heading(v, self.model.soles, m["to_heading"])
            over = hip_strategy.overshoot(cops, v["hip.margin"])
            if over * rate_x >= 0.0:   # only while the mass centre moves towards that edge (heel: backward)
                over = 0.0
            # the ankles give up part of what the hips take over (the hip torque held from the last
            # step), as far as the CoP stays beyond the capture point
            xi = hip_strategy.capture_point(m["offset"][0], m["lean_rate"][0] * m["height"], m["height"])
            cop = float(np.mean([a for a, _ in cops])) if cops else xi
            ankle_x += hip_strategy.capped_relief(v["hip.ankle"] * self.hip.torque, self._weight, xi, cop)
        mode_y = -(kp * lean_y + kd * rate_y)
        share = 1.0 / m["touching"] if m["touching"] else 0.0
        for leg, turn, lean_joints in zip(LEGS, self._turn, self._lean_joints):
            # the law's rotations and torques are about the heading's x (roll) and y (pitch); a leg
            # turned out by `turn` (hip yaw) has its roll and pitch joints turned with it
            put = _turned(math.cos(turn), math.sin(turn))
            a_p, a_r, h_r, h_p = (leg[k] - 1 for k in ("ankle_pitch", "ankle_roll", "hip_roll", "hip_pitch"))
            if lean_joints is None:   # feet together: the ankle pitch joints are the heading's y
                put(q_ref, a_r, a_p, roll_ref, pitch_ref)
                put(dq_ref, a_r, a_p, roll_rate, pitch_rate)
                put(tau, a_r, a_p, 0.5 * share * mode_y, share * ankle_x)
                put(q_ref, h_r, h_p, -roll_ref, 0.0)
                put(dq_ref, h_r, h_p, -roll_rate, 0.0)
                put(tau, h_r, h_p, -0.5 * share * mode_y, 0.0)
            else:   # splayed legs: both leans resolved on the whole leg (leg_lean.nominal_lean)
                sagittal, frontal = lean_joints
                put(tau, a_r, a_p, 0.0, share * ankle_x)
                tau += share * mode_y * frontal / (frontal @ frontal)
        pelvis = None
        if self._pelvis_motion is not None:   # the legs' references: the pelvis leaned, each leg's exact inverse
            pelvis = leaned_legs(self.model, self._data, self._pelvis_motion, pitch_ref, roll_ref, pitch_rate,
                                 roll_rate, q_ref, dq_ref)
        # the trunk (the base; the pelvis is the waist joints' child: trunk = pelvis - q_waist):
        # waist roll follows the pelvis's parallelogram tilt; a PD on the trunk's world attitude
        # (a positive waist torque turns the trunk the negative way)
        q_ref[WAIST_ROLL - 1] += g * tilt[0]
        dq_ref[WAIST_ROLL - 1] += g * tilt_rate[0]
        if pelvis is not None and m["touching_soles"]:   # splayed legs: the reference posture's statics fed forward
            field = hip_strategy.GRAVITY * np.array([-giv_lean[0], -giv_lean[1], -1.0])   # the lean's vertical
            tau += static_torques(self.model, self._data, self._pelvis_motion, q_ref, pelvis, field, m["to_heading"],
                                  m["sole_rotation"], m["touching_soles"])
        err = m["trunk"] - trunk_target
        tau[WAIST_ROLL - 1] += v["trunk.kp"] * err[0] + v["trunk.kd"] * m["trunk_rate"][0]
        tau[WAIST_PITCH - 1] += v["trunk.kp"] * err[1] + v["trunk.kd"] * m["trunk_rate"][1]
        if v["hip.gain"] > 0.0:
            self.hip.step(v, over, self._weight, err[1], m["trunk_rate"][1], h, q_ref, dq_ref, tau)
        names = self._joint_names
        out = dict(zip(names["q_ref"], q_ref.tolist()))   # tolist: the floats float() gives, at once
        out.update(zip(names["dq_ref"], dq_ref.tolist()))
        out.update(zip(names["tau_ff"], tau.tolist()))
        out.update({"lean.x": float(lean_x), "lean.y": float(lean_y), "offset.x": float(m["offset"][0]),
                    "offset.y": float(m["offset"][1]), "tilt.pitch": m["tilt_pitch"], "tilt.roll": m["tilt_roll"],
                    "hip.overshoot": float(over), "hip.torque": float(self.hip.torque),
                    "xcom.x": float(m["xcom"][0]), "xcom.y": float(m["xcom"][1]),
                    "xcom.margin": float(m["xcom_margin"])})
        return out

    def _nominal_lean(self) -> tuple[list, dict | None]:
        """leg_lean.nominal_lean of the nominal posture: per leg the leans' joint increments, and the
        splayed legs' nominal geometry (None for feet together)."""
        q, first, turn = self._nominal_heading()
        return nominal_lean(self.model, self._data, q, first, turn, self._vector("q_nominal"))

    def _frontal_bound(self, roll: float, rate: float) -> tuple[float, float]:
        """The splayed legs' frontal lean reference and its rate within lean.frontal_max (the
        rate 0 where the bound holds it); feet together, as given."""
        bound = self.values["lean.frontal_max"]
        if self._pelvis_motion is None or abs(roll) <= bound:
            return roll, rate
        return math.copysign(bound, roll), 0.0

    def _aligned(self, tilt: np.ndarray) -> np.ndarray:
        """The references (n) the law gives at a deck tilt (roll, pitch: about the heading's x and
        y) with every lean, rate and filter at rest: the terms `law` scales by tilt.gain."""
        g = self.values["tilt.gain"]
        q, dq = self._vector("q_nominal"), np.zeros(self.model.n)
        roll, pitch = g * tilt[0], g * tilt[1]
        if self._pelvis_motion is not None:   # the legs bounded as `law` bounds them; the waist is not
            leaned_legs(self.model, self._data, self._pelvis_motion, pitch, self._frontal_bound(roll, 0.0)[0], 0.0,
                        0.0, q, dq)
        else:
            for leg, turn in zip(LEGS, self._turn):
                put = _turned(math.cos(turn), math.sin(turn))
                put(q, leg["ankle_roll"] - 1, leg["ankle_pitch"] - 1, roll, pitch)
                put(q, leg["hip_roll"] - 1, leg["hip_pitch"] - 1, -roll, 0.0)
        q[WAIST_ROLL - 1] += roll
        return q

    def _placed_alignment(self) -> np.ndarray:
        """The deck tilt (roll, pitch) whose alignment (`_aligned`) the measured joints hold:
        Gauss-Newton from zero, so zero exactly for a person placed in the nominal posture; only
        with tilt.tau > 0 (the filter it starts)."""
        measured = self._vector("q")
        if self.values["tilt.tau"] == 0.0 or self.values["tilt.gain"] == 0.0 \
                or np.array_equal(measured, self._vector("q_nominal")):
            return np.zeros(2)
        x = np.zeros(2)
        for _ in range(IK_ITERATIONS):
            base = self._aligned(x)
            residual = base - measured
            if np.max(np.abs(residual)) < IK_TOLERANCE:
                break
            # the Jacobian where x is (a chord from zero wanders for a deck rolled 0.3 rad)
            J = np.column_stack([(self._aligned(x + step) - base) / ALIGN_STEP for step in ALIGN_STEP * np.eye(2)])
            x -= np.linalg.lstsq(J, residual, rcond=None)[0]
        return x

    def _nominal_sole_turns(self) -> np.ndarray:
        """Each leg's sole x axis from the soles' heading (their mean x axis), about the first
        sole's normal, in the nominal posture (rad; 0 for parallel soles)."""
        _, first, heading = self._nominal_heading()
        axes = [first.T @ self._data.oMf[f].rotation[:, 0] for f in self.model.sole_frame_ids]
        turns = [math.atan2(a[1], a[0]) - heading for a in axes]
        return np.array([t if abs(t) > TURN_TOLERANCE else 0.0 for t in turns])

    def _nominal_heading(self):
        """(q, R, turn) of the nominal posture after its forward kinematics in self._data: R the
        first sole's rotation, turn balance.soles_heading (measure()'s heading in that posture)."""
        joints = self._vector("q_nominal")
        q = self.model.neutral_q(joints)
        pin.framesForwardKinematics(self.model.pin_model, self._data, q)
        first = self._data.oMf[self.model.sole_frame_ids[0]].rotation
        return q, first, balance.soles_heading(self.model, joints)

    def _nominal_trunk_attitude(self) -> np.ndarray:
        """Roll and pitch of the torso relative to the first sole in the nominal posture (the
        trunk attitude the PD holds when the soles are level)."""
        pm, data = self.model.pin_model, self._data
        q = self.model.neutral_q(self._vector("q_nominal"))
        pin.framesForwardKinematics(pm, data, q)
        R = data.oMf[self.model.sole_frame_ids[0]].rotation.T @ data.oMi[1].rotation
        return np.array([math.atan2(R[2, 1], R[2, 2]), math.atan2(-R[2, 0], R[2, 2])])
