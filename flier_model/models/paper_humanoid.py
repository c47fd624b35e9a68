"""The first paper's 18-joint humanoid (Potkonjak et al., Tables 2 and 3).

Everything the paper leaves open is decided in this file, in the block ASSUMPTIONS below, and
repeated in README.md ("Assumptions"). Masses and lengths are the paper's Table 2; gains are
Table 3 (k1 = 1000, k2 = 2000 read from the garbled extraction, docs/method.md §6).

Reference posture (all joint angles 0): upright, legs straight, arms hanging, all link frames
parallel to the world frame (x forward, y left, z up). Joint angles follow the right-hand rule
about the joint axis: about +y, positive knee angle is flexion, positive hip pitch swings the
thigh backward, positive ankle pitch points the toes down.
"""
from __future__ import annotations

from ..description import Description, RevoluteJoint, Segment
from ..model import FlierModel, Sole

# ------------------------------------------------------------------------------------------
# ASSUMPTIONS (not given by the paper) [choice]
# ------------------------------------------------------------------------------------------
SOLE_LENGTH = 0.24          # m, heel to toe
SOLE_WIDTH = 0.10           # m (Table 2: foot width)
ANKLE_HEIGHT = 0.10         # m (Table 2: foot height), ankle axis above the sole
ANKLE_FROM_HEEL = 0.06      # m, ankle axis a quarter of the sole length in front of the heel
HIP_HALF_SPACING = 0.09     # m, lateral distance of each hip joint from the pelvis centre
TRUNK_DEPTH = 0.20          # m, front-to-back size of the trunk and pelvis boxes
SHOULDER_BELOW_TRUNK_TOP = 0.24  # m: shoulders 0.40 m above the pelvis (Table 2), trunk is 0.64
THIGH_RADIUS, SHANK_RADIUS, ARM_RADIUS = 0.07, 0.05, 0.04  # m, uniform cylinders
# Segments are uniform solids: trunk (with head) and pelvis boxes, limbs cylinders, feet boxes.
# Joint order and axes, q1..q18 (docs/method.md §6):
#   q1 waist pitch, q2 waist roll (trunk relative to pelvis: the ZMP compensation joints);
#   q3..q8 right leg: hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll;
#   q9..q14 left leg, same order; q15 right shoulder pitch, q16 right elbow,
#   q17 left shoulder pitch, q18 left elbow.
# The leg with the larger gains (q3..q8) is the stance leg of the demonstration: the right one.
#
# The demonstration of Sec. 7 (its posture is not published). Found by a search over a few
# posture parameters for the paper's phase sequence (full sole -> left edge -> front-left
# corner): right hip roll 0.03 with the ankle roll levelling the sole, stance knee bent 0.15
# (hip and ankle pitch -0.075 each, ankle pitch a further -0.03: a slight forward lean of the
# body over the foot), waist pitch 0.1, left leg lifted (hip pitch -0.6, knee 1.2, foot level),
# both arms forward (shoulder pitch -0.8, elbows 0.3 bent back... see DEMO_POSTURE).
DEMO_DROP_HEIGHT = 0.1034    # m, sole above the support (Sec. 7)
DEMO_SUPPORT_MARGIN = 0.001  # m: the support ends this far beyond the right sole's left edge
DEMO_END_TIME = 2.0          # s
DEMO_FALL_END_TIME = 3.5     # s: the demonstration run on until the body lies at rest (paper-fall)
DEMO_POSTURE = (
    0.10, 0.0,                                  # q1 waist pitch, q2 waist roll
    0.0, 0.03, -0.075, 0.15, -0.105, -0.03,     # q3..q8 right leg
    0.0, 0.0, -0.6, 1.2, -0.6, 0.0,             # q9..q14 left leg (lifted)
    -0.8, -0.3, -0.8, -0.3,                     # q15..q18 arms
)
# Standing on both soles, knees bent 0.1 rad (hip and ankle pitch -0.05 each), the rest 0: the
# posture of the standing co-simulation cases (co_sim/cases/).
STAND_POSTURE = (0.0, 0.0) + (0.0, 0.0, -0.05, 0.1, -0.05, 0.0) * 2 + (0.0,) * 4
# Named postures, q1..q18 (rad), for case files: `"initial.q" = "stand"` (each FMU carries them: fmu_src/build.py).
POSTURES = {"stand": STAND_POSTURE, "demo": DEMO_POSTURE}
# ------------------------------------------------------------------------------------------

TRUNK_MASS, PELVIS_MASS, THIGH_MASS, SHANK_MASS, FOOT_MASS = 30.85, 6.96, 8.41, 3.21, 1.53
FOREARM_MASS, UPPER_ARM_MASS = 2.07, 1.14
TRUNK_HEIGHT, PELVIS_HEIGHT, THIGH_LENGTH, SHANK_LENGTH = 0.64, 0.15, 0.44, 0.42
FOREARM_LENGTH, UPPER_ARM_LENGTH = 0.308, 0.264
TRUNK_WIDTH, PELVIS_WIDTH = 0.40, 0.27

GAINS_K = (1000, 2000, 120, 600, 800, 400, 800, 200, 120, 600, 200, 200, 200, 200, 20, 20, 20, 20)
GAINS_B = (5.0,) * 18

JOINT_LABELS = (
    "q1 waist_pitch", "q2 waist_roll",
    "q3 right_hip_yaw", "q4 right_hip_roll", "q5 right_hip_pitch", "q6 right_knee",
    "q7 right_ankle_pitch", "q8 right_ankle_roll",
    "q9 left_hip_yaw", "q10 left_hip_roll", "q11 left_hip_pitch", "q12 left_knee",
    "q13 left_ankle_pitch", "q14 left_ankle_roll",
    "q15 right_shoulder_pitch", "q16 right_elbow", "q17 left_shoulder_pitch", "q18 left_elbow",
)

X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)


def _leg(side: str, sign: float) -> tuple[list[Segment], list[RevoluteJoint]]:
    p = side
    segs = [
        Segment(f"{p}_hip_yaw_link"), Segment(f"{p}_hip_roll_link"),
        Segment(f"{p}_thigh", THIGH_MASS, "cylinder", (THIGH_RADIUS, THIGH_LENGTH), (0, 0, -THIGH_LENGTH / 2)),
        Segment(f"{p}_shank", SHANK_MASS, "cylinder", (SHANK_RADIUS, SHANK_LENGTH), (0, 0, -SHANK_LENGTH / 2)),
        Segment(f"{p}_ankle_link"),
        Segment(f"{p}_foot", FOOT_MASS, "box", (SOLE_LENGTH, SOLE_WIDTH, ANKLE_HEIGHT),
                (SOLE_LENGTH / 2 - ANKLE_FROM_HEEL, 0, -ANKLE_HEIGHT / 2)),
    ]
    joints = [
        RevoluteJoint(f"{p}_hip_yaw", "pelvis", f"{p}_hip_yaw_link", (0, sign * HIP_HALF_SPACING, -PELVIS_HEIGHT), Z),
        RevoluteJoint(f"{p}_hip_roll", f"{p}_hip_yaw_link", f"{p}_hip_roll_link", (0, 0, 0), X),
        RevoluteJoint(f"{p}_hip_pitch", f"{p}_hip_roll_link", f"{p}_thigh", (0, 0, 0), Y),
        RevoluteJoint(f"{p}_knee", f"{p}_thigh", f"{p}_shank", (0, 0, -THIGH_LENGTH), Y),
        RevoluteJoint(f"{p}_ankle_pitch", f"{p}_shank", f"{p}_ankle_link", (0, 0, -SHANK_LENGTH), Y),
        RevoluteJoint(f"{p}_ankle_roll", f"{p}_ankle_link", f"{p}_foot", (0, 0, 0), X),
    ]
    return segs, joints


def _arm(side: str, sign: float) -> tuple[list[Segment], list[RevoluteJoint]]:
    p = side
    shoulder_z = TRUNK_HEIGHT / 2 - SHOULDER_BELOW_TRUNK_TOP
    segs = [
        Segment(f"{p}_upper_arm", UPPER_ARM_MASS, "cylinder", (ARM_RADIUS, UPPER_ARM_LENGTH),
                (0, 0, -UPPER_ARM_LENGTH / 2)),
        Segment(f"{p}_forearm", FOREARM_MASS, "cylinder", (ARM_RADIUS, FOREARM_LENGTH), (0, 0, -FOREARM_LENGTH / 2)),
    ]
    joints = [
        RevoluteJoint(f"{p}_shoulder_pitch", "trunk", f"{p}_upper_arm", (0, sign * TRUNK_WIDTH / 2, shoulder_z), Y),
        RevoluteJoint(f"{p}_elbow", f"{p}_upper_arm", f"{p}_forearm", (0, 0, -UPPER_ARM_LENGTH), Y),
    ]
    return segs, joints


def description() -> Description:
    """The segment tree; the trunk (basic body) frame is at the trunk's mass centre."""
    segs = [
        Segment("trunk", TRUNK_MASS, "box", (TRUNK_DEPTH, TRUNK_WIDTH, TRUNK_HEIGHT), (0, 0, 0)),
        Segment("waist_link"),
        Segment("pelvis", PELVIS_MASS, "box", (TRUNK_DEPTH, PELVIS_WIDTH, PELVIS_HEIGHT), (0, 0, -PELVIS_HEIGHT / 2)),
    ]
    joints = [
        RevoluteJoint("waist_pitch", "trunk", "waist_link", (0, 0, -TRUNK_HEIGHT / 2), Y),
        RevoluteJoint("waist_roll", "waist_link", "pelvis", (0, 0, 0), X),
    ]
    # Order of addition fixes Pinocchio's joint order, which must be q1..q18.
    for part in (_leg("right", -1.0), _leg("left", 1.0), _arm("right", -1.0), _arm("left", 1.0)):
        segs += part[0]
        joints += part[1]
    return Description("paper_humanoid", segs, joints)


def soles() -> tuple[Sole, Sole]:
    center = (SOLE_LENGTH / 2 - ANKLE_FROM_HEEL, 0.0, -ANKLE_HEIGHT)
    return (Sole("right_foot", "right_foot", center, SOLE_LENGTH, SOLE_WIDTH),
            Sole("left_foot", "left_foot", center, SOLE_LENGTH, SOLE_WIDTH))


def paper_humanoid(*, q_reference=None) -> FlierModel:
    """The paper's humanoid: n = 18, 70.53 kg, 1.75 m, Table 3 gains."""
    return FlierModel.from_description(description(), soles=soles(), k=GAINS_K, b=GAINS_B,
                                       q_reference=q_reference, joint_labels=JOINT_LABELS)
