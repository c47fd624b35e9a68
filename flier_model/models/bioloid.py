"""The second paper's 10-joint Bioloid humanoid (legs only).

The paper gives no numbers; these are those of a ROBOTIS Bioloid Premium in its humanoid
form, rounded: total 1.70 kg, about 0.41 m tall, each leg joint one Dynamixel AX-12A servo
(55 g, 1.5 N m stall torque). [choice] All values below stand here and in README.md.

Joints (per leg, hip to foot): hip roll, hip pitch, knee, ankle pitch, ankle roll; q1..q5 the
right leg, q6..q10 the left. Axes and signs as in the paper humanoid (right-hand rule; positive
knee angle is flexion).
"""
from __future__ import annotations

from ..description import Description, RevoluteJoint, Segment
from ..model import FlierModel, Sole

# [choice] Bioloid Premium, humanoid type A, rounded
TORSO_MASS = 0.90            # kg: chest, arms (6 servos), head, CM-510 controller, battery
TORSO_SIZE = (0.10, 0.17, 0.20)  # m (depth, width, height incl. head)
HIP_LINK_MASS = 0.06         # kg: hip roll servo bracket
THIGH_MASS, SHANK_MASS = 0.10, 0.10   # kg each: servo plus frames
THIGH_LENGTH, SHANK_LENGTH = 0.075, 0.075  # m
ANKLE_LINK_MASS = 0.06       # kg: ankle pitch servo
FOOT_MASS = 0.08             # kg: ankle roll servo and sole plate
HIP_DROP = 0.03              # m: hip pitch axis below the torso bottom
HIP_HALF_SPACING = 0.037     # m
ANKLE_HEIGHT = 0.033         # m, ankle axes above the sole
SOLE_LENGTH, SOLE_WIDTH = 0.104, 0.066  # m; ankle above the sole centre
GAIN_K, GAIN_B = 10.0, 0.05  # N m/rad, N m s/rad: a linearised AX-12A position loop
# Reference posture: knees bent (hip pitch -0.3, knee 0.6, ankle pitch -0.3 rad, soles flat),
# as the robot stands; straight legs in double support make the 12 sole constraints redundant.
STANCE = (0.0, -0.3, 0.6, -0.3, 0.0) * 2
# Named postures, q1..q10 (rad), for case files: `"initial.q" = "stand"` (each FMU carries them: fmu_src/build.py).
POSTURES = {"stand": STANCE}

JOINT_LABELS = tuple(f"q{i + 1} {side}_{j}" for i, (side, j) in enumerate(
    (s, j) for s in ("right", "left") for j in ("hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")))

X, Y = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)


def description() -> Description:
    segs = [Segment("torso", TORSO_MASS, "box", TORSO_SIZE, (0, 0, 0))]
    joints = []
    for side, sign in (("right", -1.0), ("left", 1.0)):
        segs += [
            Segment(f"{side}_hip_link", HIP_LINK_MASS, "box", (0.03, 0.03, HIP_DROP), (0, 0, HIP_DROP / 2)),
            Segment(f"{side}_thigh", THIGH_MASS, "box", (0.035, 0.035, THIGH_LENGTH), (0, 0, -THIGH_LENGTH / 2)),
            Segment(f"{side}_shank", SHANK_MASS, "box", (0.035, 0.035, SHANK_LENGTH), (0, 0, -SHANK_LENGTH / 2)),
            Segment(f"{side}_ankle_link", ANKLE_LINK_MASS, "box", (0.03, 0.03, 0.03), (0, 0, 0)),
            Segment(f"{side}_foot", FOOT_MASS, "box", (SOLE_LENGTH, SOLE_WIDTH, ANKLE_HEIGHT),
                    (0, 0, -ANKLE_HEIGHT / 2)),
        ]
        hip = (0, sign * HIP_HALF_SPACING, -TORSO_SIZE[2] / 2 - HIP_DROP)
        joints += [
            RevoluteJoint(f"{side}_hip_roll", "torso", f"{side}_hip_link", hip, X),
            RevoluteJoint(f"{side}_hip_pitch", f"{side}_hip_link", f"{side}_thigh", (0, 0, 0), Y),
            RevoluteJoint(f"{side}_knee", f"{side}_thigh", f"{side}_shank", (0, 0, -THIGH_LENGTH), Y),
            RevoluteJoint(f"{side}_ankle_pitch", f"{side}_shank", f"{side}_ankle_link", (0, 0, -SHANK_LENGTH), Y),
            RevoluteJoint(f"{side}_ankle_roll", f"{side}_ankle_link", f"{side}_foot", (0, 0, 0), X),
        ]
    return Description("bioloid", segs, joints)


def bioloid(*, q_reference=None) -> FlierModel:
    soles = tuple(Sole(f"{s}_foot", f"{s}_foot", (0.0, 0.0, -ANKLE_HEIGHT), SOLE_LENGTH, SOLE_WIDTH)
                  for s in ("right", "left"))
    return FlierModel.from_description(description(), soles=soles, k=[GAIN_K] * 10, b=[GAIN_B] * 10,
                                       q_reference=STANCE if q_reference is None else q_reference,
                                       joint_labels=JOINT_LABELS)
