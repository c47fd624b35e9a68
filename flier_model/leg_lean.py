"""The lean kinematics of a stance with the legs splayed (flier_model/balance.py's stance at
sea), FMI-free: the joint increments of the posture controller's two leans at first order, the
leaned pelvis's pose over the soles at any lean (the four-bar of legs, pelvis and deck frontally,
a rigid turn about the ankles sagittally) and the legs' exact inverse kinematics for it, so that
the two legs' references close the chain through the deck. Used by flier_model/posture.py.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pinocchio as pin

from flier_model.contact import Character
from flier_model.friction import torsional_radius
from flier_model.objects import rpy_to_matrix
from flier_model.spatial import cross

# The paper humanoid's joints the law uses (1-based, README "Assumptions"): per leg
# (right, left) hip roll, ankle pitch, ankle roll; the waist pitch and roll.
LEGS = ({"hip_roll": 4, "hip_pitch": 5, "ankle_pitch": 7, "ankle_roll": 8},
        {"hip_roll": 10, "hip_pitch": 11, "ankle_pitch": 13, "ankle_roll": 14})
LEG_JOINTS = (range(3, 9), range(9, 15))   # each leg's six joints, hip yaw to ankle roll (1-based)
TURN_TOLERANCE = 1e-12   # rad: a sole turned less than this from the heading is parallel to it
WAIST_PITCH, WAIST_ROLL = 1, 2
IK_ITERATIONS, IK_TOLERANCE = 20, 1e-12   # the legs' Newton solutions (rad, m of the pose or distance error)
# rad (the joints), rad (d): a Newton step's largest move. A start far from the solution (the first
# alignment to a deck rolled 0.3 rad, from the nominal posture) wanders with whole steps; a step
# from the last sample's solution is normally far smaller than this.
IK_MAX_STEP = 0.2
IK_LIMITED_ITERATIONS = 60   # the iterations allowed once a step was limited (a far start)


def _limited(step, limit: int):
    """A Newton step (a number or an array) scaled to at most IK_MAX_STEP in its largest entry, and
    the iteration limit from then on (IK_LIMITED_ITERATIONS once a step was limited)."""
    largest = float(np.max(np.abs(step)))
    if largest <= IK_MAX_STEP:
        return step, limit
    return step * (IK_MAX_STEP / largest), IK_LIMITED_ITERATIONS
RATE_STEP = 1e-4   # s: the central difference of the pelvis's pose that gives its twist at the leans' rates


def nominal_lean(model, data, q, first, turn, q_nominal) -> tuple[list, dict | None]:
    """Per leg, (sagittal, frontal): the joint increments (n) of 1 rad of the law's two leans in
    the nominal posture (q, after its forward kinematics in `data`; `first` the first sole's rotation,
    `turn` the soles' heading from it), or None where the legs are parallel and upright (feet together: the
    ankle pitch and the parallelogram of ankle and hip roll are the leans).

    Sagittal: the leg turns rigidly about the heading's y axis through its ankle, relative to
    its sole (the sense of a positive ankle pitch). In a stance with the legs splayed (hip
    roll) the ankle pitch axis tilts out of the horizontal, so a lean at the ankle pitch joints
    alone would twist each leg about the vertical, the two the opposite ways, and the soles
    would take the twist as torsion.
    Frontal: the four-bar of the splayed legs, the pelvis and the deck: each leg turns rigidly
    about the heading's x axis through its ankle (the sense of a positive ankle roll), and the
    pelvis rolls as the two hips it joins move (the parallelogram of parallel legs generalised).
    Also returns the nominal geometry the finite leans start from (pelvis_pose, leaned_legs), the
    controller's state: None for feet together."""
    pm = model.pin_model
    heading = first @ rpy_to_matrix(0.0, 0.0, turn)
    x_heading, y_heading = heading[:, 0], heading[:, 1]
    ankles = [data.oMi[leg["ankle_pitch"] + 1].translation for leg in LEGS]   # Pinocchio's index: 1 is the base
    hips = [data.oMi[leg["hip_roll"] + 1].translation for leg in LEGS]
    axes = [data.oMi[leg["ankle_pitch"] + 1].rotation[:, 1] for leg in LEGS]
    if all(np.linalg.norm(cross(axis, y_heading)) < TURN_TOLERANCE for axis in axes):
        return [None] * len(LEGS), None
    # the hips' vertical speeds per rad of the legs' turn about x, and the pelvis's roll they give it
    x_leg = -x_heading   # a positive ankle roll turns the sole about +x relative to the leg: the leg about -x
    rise = [cross(x_leg, hip - ankle) for hip, ankle in zip(hips, ankles)]
    pelvis_roll = (rise[1][2] - rise[0][2]) / ((hips[1] - hips[0]) @ y_heading)   # about +x, per rad
    out = []
    for leg, joints, sole, ankle, hip, axis in zip(LEGS, LEG_JOINTS, model.sole_frame_ids, ankles, hips, axes):
        J = pin.computeFrameJacobian(pm, data, q, sole, pin.LOCAL_WORLD_ALIGNED)
        J = J[:, [pm.joints[j + 1].idx_v for j in joints]]
        sole_point = data.oMf[sole].translation
        sagittal = math.copysign(1.0, axis @ y_heading) * y_heading   # the sole's turn relative to the pelvis
        # frontal: the pelvis relative to the sole turns by pelvis_roll about x with its hip point moving
        # as the leg's turn carries it; the sole relative to the pelvis is the opposite motion
        w_pelvis = pelvis_roll * x_heading
        v_pelvis_at_sole = cross(x_leg, hip - ankle) + cross(w_pelvis, sole_point - hip)
        columns = []
        for twist in (np.concatenate([cross(sagittal, sole_point - ankle), sagittal]),
                      np.concatenate([-v_pelvis_at_sole, -w_pelvis])):
            increments = np.zeros(model.n)
            increments[[j - 1 for j in joints]] = np.linalg.solve(J, twist)
            columns.append(increments)
        columns[1][WAIST_ROLL - 1] = pelvis_roll / len(LEGS)   # the trunk stays upright over the rolling pelvis
        out.append(tuple(columns))
    pelvis = data.oMi[pm.parents[LEG_JOINTS[0][0] + 1]]   # the hip yaw joints' parent
    # the finite leans (pelvis_pose): the geometry of the nominal posture, world axes of its kinematics
    motion = {"pelvis": pelvis.homogeneous.copy(), "ankles": np.array(ankles), "hips": np.array(hips),
              "soles": np.array([data.oMf[f].homogeneous for f in model.sole_frame_ids]),
              "x_leg": x_leg, "y_pelvis": -math.copysign(1.0, axes[0] @ y_heading) * y_heading,
              "legs": np.array(q_nominal, dtype=float), "spread": np.zeros(1), "pelvis_roll": np.array(pelvis_roll)}
    return out, motion


def pelvis_pose(motion: dict, pitch: float, roll: float) -> pin.SE3:
    """The pelvis's pose (world axes of the nominal posture's kinematics, the soles where they
    stand) at the leans pitch, roll (rad), the finite motions whose first order the columns of
    nominal_lean are. Frontal, the four-bar of the splayed legs, the pelvis and the deck:
    each leg turns rigidly about the heading's x through its ankle, the right by roll + d and
    the left by roll - d, d (second order in roll) such that the hips stay as far apart as the
    pelvis holds them; the pelvis follows its two hips. Sagittal: the whole body turns by pitch
    about the line through the two ankles (the heading's y), as one rigid body."""
    a, h0, x = motion["ankles"], motion["hips"], motion["x_leg"]
    across = h0[1] - h0[0]
    apart = float(np.linalg.norm(across))

    arms = [hip - ankle for ankle, hip in zip(a, h0)]   # each hip from its ankle, the same every Newton step

    def hips(d):
        return [ankle + pin.exp3(x * turn) @ arm for ankle, arm, turn in zip(a, arms, (roll + d, roll - d))]

    d = float(motion["spread"][0])
    iteration, limit = 0, IK_ITERATIONS
    while True:   # Newton on |h_l - h_r| = apart from the last step's d
        right, left = hips(d)
        gap = left - right
        length = np.linalg.norm(gap)
        miss = float(length) - apart
        if abs(miss) < IK_TOLERANCE:
            break
        iteration += 1
        if iteration > limit:
            raise RuntimeError(f"the legs' four-bar did not close at the frontal lean {roll:g} rad")
        slope = gap @ (-cross(x, left - a[1]) - cross(x, right - a[0])) / length
        step, limit = _limited(miss / slope, limit)
        d -= step
    motion["spread"][0] = d
    u0, u1 = (v - (v @ x) * x for v in (across, gap))   # the hip line across the legs' plane
    turn = math.atan2(x @ cross(u1, u0), u0 @ u1)   # about -x_leg (the heading's x)
    rolled = pin.exp3(-x * turn)
    frontal = pin.SE3(rolled, right - rolled @ h0[0])
    pitched = pin.exp3(motion["y_pelvis"] * pitch)
    sagittal = pin.SE3(pitched, a[0] - pitched @ a[0])
    return sagittal * frontal * pin.SE3(motion["pelvis"])


def _span(indices: list[int]):
    """The indices as a slice where they are consecutive (a leg's joints: a view, not the copy and
    the conversion a list index costs on every use), else as given."""
    first = indices[0]
    return slice(first, first + len(indices)) if indices == list(range(first, first + len(indices))) else indices


def leaned_legs(model, data, motion: dict, pitch: float, roll: float, pitch_rate: float, roll_rate: float,
                q_ref, dq_ref) -> pin.SE3:
    """Sets the legs' references in q_ref, dq_ref (and adds the waist roll's) for the leans pitch,
    roll (rad) and their rates, with the legs splayed: the pelvis where pelvis_pose puts it over
    the soles, each leg's six joints that pose's exact inverse kinematics (Newton from the last
    step's), the rates those of the pelvis's twist, so the two legs' references close the chain
    through the deck at any lean. A lean added to the references joint by joint (linear in the
    lean) leaves a closure error of second order that the legs' PD joints fight: the hip yaw
    joints then twist the two soles the opposite ways (torsion)."""
    pm = model.pin_model
    spread = motion["spread"].copy()
    ahead, behind = (pelvis_pose(motion, pitch + e * pitch_rate, roll + e * roll_rate)
                     for e in (RATE_STEP, -RATE_STEP))
    motion["spread"][:] = spread
    rate = pin.log6(ahead * behind.inverse()) * (0.5 / RATE_STEP)   # the pelvis's twist, world axes
    pelvis = pelvis_pose(motion, pitch, roll)
    legs = motion["legs"]
    q = model.neutral_q(legs)
    pelvis_id = pm.parents[LEG_JOINTS[0][0] + 1]
    to_pelvis = pelvis.inverse()
    # data holds the kinematics of q at the top of each Newton step (the second leg starts from
    # the first's last); the legs' joints do not move the pelvis, so its inverse is taken once
    pin.forwardKinematics(pm, data, q)
    from_pelvis = data.oMi[pelvis_id].inverse()
    for joints, sole, sole_pose in zip(LEG_JOINTS, model.sole_frame_ids, motion["soles"]):
        sole_pose = pin.SE3(sole_pose)
        target = to_pelvis * sole_pose   # the sole in the pelvis's frame
        columns = _span([pm.joints[j + 1].idx_v for j in joints])
        rows = _span([pm.joints[j + 1].idx_q for j in joints])
        iteration, limit = 0, IK_ITERATIONS
        while True:
            pin.updateFramePlacement(pm, data, sole)
            J = pin.computeFrameJacobian(pm, data, q, sole, pin.LOCAL)[:, columns]
            error = pin.log6((from_pelvis * data.oMf[sole]).inverse() * target).vector
            if abs(error).max() < IK_TOLERANCE:
                break
            iteration += 1
            if iteration > limit:
                raise RuntimeError(f"the legs' inverse kinematics did not converge at the leans ({pitch:g}, {roll:g})")
            step, limit = _limited(np.linalg.solve(J, error), limit)
            q[rows] += step
            pin.forwardKinematics(pm, data, q)
        # the sole fixed, the pelvis moving at `rate`: the sole's twist relative to the pelvis, sole axes
        references = _span([j - 1 for j in joints])
        dq_ref[references] = np.linalg.solve(J, sole_pose.actInv(-rate).vector)
        q_ref[references] = q[rows]
    legs[:] = q[7:]
    q_ref[WAIST_ROLL - 1] += roll * motion["pelvis_roll"]
    dq_ref[WAIST_ROLL - 1] += roll_rate * motion["pelvis_roll"]
    return pelvis


@functools.lru_cache(maxsize=16)
def _wrench_scale(length: float, width: float) -> np.ndarray:
    """diag(1, 1, 1, rho, rho, rho) of a full sole length x width (static_torques' moments over rho),
    read-only: one array per sole shape, not one a step."""
    scale = np.diag([1.0, 1.0, 1.0] + [torsional_radius(Character.FULL, length, width)] * 3)
    scale.setflags(write=False)
    return scale


def static_torques(model, data, motion: dict, q_ref, pelvis: pin.SE3, field_heading, to_heading, sole_rotation,
                   soles) -> np.ndarray:
    """The joint torques (n) that hold the reference posture q_ref, its pelvis at `pelvis` over
    the soles (pelvis_pose), in static equilibrium on the touching `soles` (indices) under the
    uniform field `field_heading` (m/s^2, heading axes; `to_heading` world -> heading, and
    `sole_rotation` (i, R) a touching sole's rotation in the world): the soles' wrenches the
    least-squares split of the load (forces in N, moments in N m over the sole's torsional radius
    rho), which carries no internal load (no thrust of the splayed legs, no opposite torsions);
    the joints' torques then follow from the legs' statics [choice]. Fed forward, the PD joints
    hold the posture without the deflection of a sag, whose joint-space stiffness would load the
    soles with internal thrust and torsion."""
    pm = model.pin_model
    pelvis_id = pm.parents[LEG_JOINTS[0][0] + 1]
    q = model.neutral_q(q_ref)
    pin.forwardKinematics(pm, data, q)
    q[:7] = pin.SE3ToXYZQUAT(pelvis * data.oMi[pelvis_id].inverse())   # the torso where that pelvis puts it
    # the field to the nominal kinematics' axes through a touching sole's rotation in the world and
    # in the nominal posture
    i, world = sole_rotation
    field = pin.SE3(motion["soles"][i]).rotation @ world.T @ to_heading.T @ field_heading
    saved = pm.gravity.linear.copy()
    pm.gravity.linear = field
    try:
        load = pin.computeGeneralizedGravity(pm, data, q)
    finally:
        pm.gravity.linear = saved
    # computeFrameJacobian places its sole's support chain from q itself (no forward kinematics needed)
    scale = [_wrench_scale(s.length, s.width) for s in (model.soles[k] for k in soles)]
    jacobians = [pin.computeFrameJacobian(pm, data, q, model.sole_frame_ids[k], pin.LOCAL_WORLD_ALIGNED) for k in soles]
    split = np.linalg.lstsq(np.hstack([J[:, :6].T @ d for J, d in zip(jacobians, scale)]), load[:6], rcond=None)[0]
    wrenches = [d @ w for d, w in zip(scale, np.split(split, len(soles)))]
    return load[6:] - sum(J[:, 6:].T @ w for J, w in zip(jacobians, wrenches))
