"""A person from stature, mass and sex: de Leva's (1996) segment parameters on the paper
humanoid's 18-joint layout.

Source of every inertial number here [the tables below are data, with their citation]:
de Leva P., "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters",
J. Biomech. 29(9):1223-1230, 1996, Table 4: per segment and sex the mean segment length of his
samples (mm), the mass (% of body mass), the mass-centre position (% of the segment length from
the first endpoint) and the radii of gyration about the sagittal, transverse and longitudinal
axes (% of the segment length). His samples' mean statures are 1741 mm (male) and 1735 mm
(female); a segment's length is his mean length scaled by stature / that stature.

Endpoints (the segment definitions of Table 4 used here; joint centres where the model has a
joint):
- head (with neck): VERT (vertex, top of the head) to MIDG (mid-gonion, the jaw angles);
- upper trunk UPT: SUPR (suprasternale, the top of the sternum) to XYPH (xiphoid process);
- middle trunk MPT: XYPH to OMPH (omphalion, the navel);
- lower trunk LPT (the pelvis): OMPH to MIDH (mid-point of the hip joint centres);
- upper arm: SJC to EJC (shoulder and elbow joint centres);
- forearm: EJC to WJC (wrist joint centre);
- hand: WJC to MET3 (third metacarpale head);
- thigh: HJC (hip joint centre) to KJC (knee joint centre);
- shank: KJC to LMAL (lateral malleolus, taken as the ankle joint);
- foot: HEEL (the heel's back) to TTIP (the tip of the longest toe).

How they sit on the paper humanoid's links (flier_model/models/paper_humanoid.py, its joint
order q1..q18 and joint names, so every FMU variable, the postures "stand" and "demo" and any
controller written for Flier.fmu apply):
- trunk (the basic body) = head + UPT + MPT (the paper lumps the head into the trunk too); the
  waist joints q1, q2 at OMPH; pelvis = LPT; the forearm carries the hand (the paper has no
  wrist);
- the vertical stack, from the sole up: the ankle (LMAL) at ANKLE_HEIGHT_RATIO x stature, the
  shank, the thigh, the pelvis and, from OMPH up, MPT and UPT at their lengths; the head fills
  the rest up to the vertex at exactly the stature [choice: de Leva's lengths are straight
  distances between landmarks that are not in one vertical line: from the ankle up, shank,
  thigh, his trunk CERV-MIDH (603.3 / 614.8 mm) and head VERT-CERV (242.9 / 243.7 mm) end 29 mm
  above the stature for men and 8 mm below it for women; the neck, the least vertical of them,
  takes up the difference];
  the shoulder joints at SUPR's height [choice];
- every mass centre on its segment's joint-to-joint line (Table 4 gives positions along it),
  the foot's at half the ankle height [choice];
- the axes: sagittal = antero-posterior x, transverse = medio-lateral y, longitudinal = z (the
  foot's longitudinal axis is x: its sagittal radius is taken about z) [choice: the anatomical
  names of the axes; the trunk's and the hand's sagittal radii exceed their transverse ones, as
  their widths say about x];
- a link of several de Leva segments gets their masses, mass centre and inertia by the
  parallel-axis theorem (all their mass centres are on one vertical line in the link).

Everything else is geometry for the look and the soft contact (mass and inertia do not depend
on it): cylinders for the limbs of the segment's length and of the radius a uniform density
BODY_DENSITY gives; the trunk a box from OMPH to SUPR and a sphere for the head, the pelvis a
box, both as wide as the stature ratios below and as deep as BODY_DENSITY gives; the feet boxes
of the sole's size up to the ankle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..description import Description, RevoluteJoint, Segment, Solid
from ..model import FlierModel, Sole
from .paper_humanoid import JOINT_LABELS, POSTURES, STAND_POSTURE, X, Y, Z


@dataclass(frozen=True)
class DeLevaSegment:
    """One row of de Leva (1996) Table 4 for one sex.

    length: his sample's mean length, mm; mass: % of body mass; com: mass-centre position, % of
    the length from the first endpoint; r_sag, r_trv, r_lon: radii of gyration, % of the length.
    """

    length: float
    mass: float
    com: float
    r_sag: float
    r_trv: float
    r_lon: float


def _rows(**rows) -> dict[str, DeLevaSegment]:
    return {name: DeLevaSegment(*values) for name, values in rows.items()}


# de Leva (1996), Table 4 (endpoints in the module docstring): length mm, mass %, CM %, r_sag %, r_trv %, r_lon %.
DE_LEVA = {
    "male": _rows(
        head=(203.3, 6.94, 59.76, 36.2, 37.6, 31.2),
        upper_trunk=(170.7, 15.96, 29.99, 71.6, 45.4, 65.9),
        middle_trunk=(215.5, 16.33, 45.02, 48.2, 38.3, 46.8),
        lower_trunk=(145.7, 11.17, 61.15, 61.5, 55.1, 58.7),
        upper_arm=(281.7, 2.71, 57.72, 28.5, 26.9, 15.8),
        forearm=(268.9, 1.62, 45.74, 27.6, 26.5, 12.1),
        hand=(86.2, 0.61, 79.00, 62.8, 51.3, 40.1),
        thigh=(422.2, 14.16, 40.95, 32.9, 32.9, 14.9),
        shank=(434.0, 4.33, 44.59, 25.5, 24.9, 10.3),
        foot=(258.1, 1.37, 44.15, 25.7, 24.5, 12.4),
    ),
    "female": _rows(
        head=(200.2, 6.68, 58.94, 33.0, 35.9, 31.8),
        upper_trunk=(142.5, 15.45, 20.77, 74.6, 50.2, 71.8),
        middle_trunk=(205.3, 14.65, 45.12, 43.3, 35.4, 41.5),
        lower_trunk=(181.5, 12.47, 49.20, 43.3, 40.2, 44.4),
        upper_arm=(275.1, 2.55, 57.54, 27.8, 26.0, 14.8),
        forearm=(264.3, 1.38, 45.59, 26.1, 25.7, 9.4),
        hand=(78.0, 0.56, 74.74, 53.1, 45.4, 33.5),
        thigh=(368.5, 14.78, 36.12, 36.9, 36.4, 16.2),
        shank=(432.3, 4.81, 44.16, 27.1, 26.7, 9.3),
        foot=(228.3, 1.29, 40.14, 29.9, 27.9, 13.9),
    ),
}
SAMPLE_STATURE = {"male": 1.741, "female": 1.735}  # m, de Leva's (1996) mean statures
# The segments a whole body has once (the others twice, left and right).
SINGLE = ("head", "upper_trunk", "middle_trunk", "lower_trunk")
# The Table 4 masses sum to 100.00 % (male) and 99.99 % (female, rounding): each is divided by
# that sum so the segments make up the body's mass exactly [choice].

# Stature ratios of Drillis and Contini (1966), as drawn in Winter D.A., "Biomechanics and Motor
# Control of Human Movement", 4th ed., 2009, Fig. 4.1:
ANKLE_HEIGHT_RATIO = 0.039   # ankle above the sole
FOOT_WIDTH_RATIO = 0.055     # the sole's width
CHEST_WIDTH_RATIO = 0.174    # the trunk box's width
HIP_WIDTH_RATIO = 0.191      # the pelvis box's width
# [choice] hip joint centres 0.0928 x stature apart: 0.167 m at 1.80 m, the spacing of the hip
# joints in OpenSim's gait2392 model (+-0.0835 m), taken as a 1.80 m adult's (its stature not
# checked), and within 2 % of example-robot-data's human.urdf (+-0.082 m).
HIP_SPACING_RATIO = 0.0928
# [choice] the ankle a quarter of the foot length in front of the heel (the paper humanoid's
# ANKLE_FROM_HEEL / SOLE_LENGTH); the sole runs heel to toe tip.
ANKLE_FROM_HEEL_RATIO = 0.25
# [choice] 1050 kg/m^3, about the body's mean density (Dempster's segment densities are 1.0 to
# 1.1 g/cm^3): sizes the limb cylinders, the head sphere and the trunk and pelvis boxes' depth.
BODY_DENSITY = 1050.0

HEIGHT_RANGE = (1.0, 2.3)    # m, accepted statures
MASS_RANGE = (20.0, 250.0)   # kg, accepted body masses
SEXES = ("male", "female")


def check_person(height: float, mass: float, sex: str) -> tuple[float, float, str]:
    """The validated (height m, mass kg, sex); ValueError naming the value and the fix."""
    try:
        h, m = float(height), float(mass)
    except (TypeError, ValueError):
        raise ValueError(f"human: height and mass must be numbers (m, kg), got {height!r}, {mass!r}") from None
    if not (math.isfinite(h) and HEIGHT_RANGE[0] <= h <= HEIGHT_RANGE[1]):
        raise ValueError(f"human: height {height!r} m must be a finite number within "
                         f"{HEIGHT_RANGE[0]}..{HEIGHT_RANGE[1]} m; give the stature in metres (e.g. 1.80)")
    if not (math.isfinite(m) and MASS_RANGE[0] <= m <= MASS_RANGE[1]):
        raise ValueError(f"human: mass {mass!r} kg must be a finite number within "
                         f"{MASS_RANGE[0]:g}..{MASS_RANGE[1]:g} kg; give the body mass in kilograms (e.g. 80)")
    s = str(sex).strip().lower() if isinstance(sex, str) else sex
    if s not in SEXES:
        raise ValueError(f"human: sex {sex!r} is not one of {list(SEXES)}; de Leva's tables are for these two")
    return h, m, s


@dataclass(frozen=True)
class Part:
    """A de Leva segment placed on a link: mass (kg), mass centre height z in the link (m),
    principal moments about its mass centre along x, y, z (kg m^2)."""

    mass: float
    z: float
    inertia: tuple[float, float, float]


def segment_parameters(name: str, height: float, mass: float, sex: str) -> tuple[float, float, float, tuple]:
    """(length m, mass kg, mass-centre distance from the first endpoint m, (I_x, I_y, I_z) kg m^2)
    of de Leva's segment `name` for a person; I = m (r L)^2 about the segment's mass centre,
    x antero-posterior (sagittal radius), y medio-lateral (transverse), z longitudinal (the
    foot's long axis is x: its longitudinal radius is about x, its sagittal one about z)."""
    height, mass, sex = check_person(height, mass, sex)
    table = DE_LEVA[sex]
    row = table[name]
    total = sum(r.mass * (1 if n in SINGLE else 2) for n, r in table.items())
    L = row.length / 1000.0 * height / SAMPLE_STATURE[sex]
    m = mass * row.mass / total
    radii = (row.r_lon, row.r_trv, row.r_sag) if name == "foot" else (row.r_sag, row.r_trv, row.r_lon)
    return L, m, row.com / 100.0 * L, tuple(m * (r / 100.0 * L) ** 2 for r in radii)


def _lump(parts: list[Part]) -> tuple[float, float, tuple[float, float, float]]:
    """Mass, mass-centre height and principal moments of parts on one vertical line."""
    m = sum(p.mass for p in parts)
    z = sum(p.mass * p.z for p in parts) / m
    ix = sum(p.inertia[0] + p.mass * (p.z - z) ** 2 for p in parts)
    iy = sum(p.inertia[1] + p.mass * (p.z - z) ** 2 for p in parts)
    iz = sum(p.inertia[2] for p in parts)
    return m, z, (ix, iy, iz)


def _cylinder_radius(mass: float, length: float) -> float:
    return math.sqrt(mass / (BODY_DENSITY * math.pi * length))


def description(height: float, mass: float, sex: str) -> Description:
    """The person's segment tree; link frames parallel to the world in the upright posture
    (x forward, y left, z up), each at its joint, the trunk's at its mass centre."""
    height, mass, sex = check_person(height, mass, sex)
    seg = {n: segment_parameters(n, height, mass, sex) for n in DE_LEVA[sex]}
    ankle_height = ANKLE_HEIGHT_RATIO * height
    L_shank, L_thigh, L_pelvis = seg["shank"][0], seg["thigh"][0], seg["lower_trunk"][0]
    L_mid, L_up = seg["middle_trunk"][0], seg["upper_trunk"][0]
    waist = ankle_height + L_shank + L_thigh + L_pelvis            # OMPH above the sole
    shoulder = L_mid + L_up                                          # SUPR above OMPH
    vertex = height - waist                                          # the top of the head above OMPH
    if vertex <= shoulder:
        raise ValueError("human: the segments leave no room for the head")  # cannot happen for de Leva's tables

    def part(name: str, first_endpoint_z: float, direction: float) -> Part:
        _, m, c, inertia = seg[name]
        return Part(m, first_endpoint_z + direction * c, inertia)

    # trunk link: head (VERT down), UPT (SUPR down), MPT (XYPH down); heights above OMPH
    trunk_m, trunk_z, trunk_i = _lump([part("head", vertex, -1.0), part("upper_trunk", shoulder, -1.0),
                                       part("middle_trunk", L_mid, -1.0)])
    pelvis_m, pelvis_z, pelvis_i = _lump([part("lower_trunk", 0.0, -1.0)])
    chest_width, hip_width = CHEST_WIDTH_RATIO * height, HIP_WIDTH_RATIO * height

    def box_depth(m, w, h):
        """Depth (m) of a box of mass m, width w and height h at the body's density."""
        return m / (BODY_DENSITY * w * h)

    torso_mass = seg["upper_trunk"][1] + seg["middle_trunk"][1]
    head_radius = (3 * seg["head"][1] / (4 * math.pi * BODY_DENSITY)) ** (1 / 3)
    trunk_solids = (
        Solid("box", (box_depth(torso_mass, chest_width, shoulder), chest_width, shoulder),
              (0.0, 0.0, shoulder / 2 - trunk_z)),
        Solid("sphere", (head_radius,), (0.0, 0.0, vertex - head_radius - trunk_z)),
    )
    segments = [
        Segment("trunk", trunk_m, com=(0.0, 0.0, 0.0), inertia=trunk_i, solids=trunk_solids),
        Segment("waist_link"),
        Segment("pelvis", pelvis_m, com=(0.0, 0.0, pelvis_z), inertia=pelvis_i,
                solids=(Solid("box", (box_depth(pelvis_m, hip_width, L_pelvis), hip_width, L_pelvis),
                              (0.0, 0.0, -L_pelvis / 2)),)),
    ]
    joints = [
        RevoluteJoint("waist_pitch", "trunk", "waist_link", (0.0, 0.0, -trunk_z), Y),
        RevoluteJoint("waist_roll", "waist_link", "pelvis", (0.0, 0.0, 0.0), X),
    ]
    L_foot = seg["foot"][0]
    foot_width = FOOT_WIDTH_RATIO * height
    heel = -ANKLE_FROM_HEEL_RATIO * L_foot  # x of the heel in the foot frame
    for side, sign in (("right", -1.0), ("left", 1.0)):
        _, m_th, c_th, i_th = seg["thigh"]
        _, m_sh, c_sh, i_sh = seg["shank"]
        _, m_ft, c_ft, i_ft = seg["foot"]
        segments += [
            Segment(f"{side}_hip_yaw_link"), Segment(f"{side}_hip_roll_link"),
            Segment(f"{side}_thigh", m_th, com=(0.0, 0.0, -c_th), inertia=i_th,
                    solids=(Solid("cylinder", (_cylinder_radius(m_th, L_thigh), L_thigh), (0.0, 0.0, -L_thigh / 2)),)),
            Segment(f"{side}_shank", m_sh, com=(0.0, 0.0, -c_sh), inertia=i_sh,
                    solids=(Solid("cylinder", (_cylinder_radius(m_sh, L_shank), L_shank), (0.0, 0.0, -L_shank / 2)),)),
            Segment(f"{side}_ankle_link"),
            Segment(f"{side}_foot", m_ft, com=(heel + c_ft, 0.0, -ankle_height / 2), inertia=i_ft,
                    solids=(Solid("box", (L_foot, foot_width, ankle_height),
                                  (heel + L_foot / 2, 0.0, -ankle_height / 2)),)),
        ]
        joints += [
            RevoluteJoint(f"{side}_hip_yaw", "pelvis", f"{side}_hip_yaw_link",
                          (0.0, sign * HIP_SPACING_RATIO * height / 2, -L_pelvis), Z),
            RevoluteJoint(f"{side}_hip_roll", f"{side}_hip_yaw_link", f"{side}_hip_roll_link", (0.0, 0.0, 0.0), X),
            RevoluteJoint(f"{side}_hip_pitch", f"{side}_hip_roll_link", f"{side}_thigh", (0.0, 0.0, 0.0), Y),
            RevoluteJoint(f"{side}_knee", f"{side}_thigh", f"{side}_shank", (0.0, 0.0, -L_thigh), Y),
            RevoluteJoint(f"{side}_ankle_pitch", f"{side}_shank", f"{side}_ankle_link", (0.0, 0.0, -L_shank), Y),
            RevoluteJoint(f"{side}_ankle_roll", f"{side}_ankle_link", f"{side}_foot", (0.0, 0.0, 0.0), X),
        ]
    L_ua, m_ua, c_ua, i_ua = seg["upper_arm"]
    L_fa = seg["forearm"][0]
    L_hand = seg["hand"][0]
    fore_m, fore_z, fore_i = _lump([part("forearm", 0.0, -1.0), part("hand", -L_fa, -1.0)])
    r_ua = _cylinder_radius(m_ua, L_ua)
    for side, sign in (("right", -1.0), ("left", 1.0)):
        segments += [
            Segment(f"{side}_upper_arm", m_ua, com=(0.0, 0.0, -c_ua), inertia=i_ua,
                    solids=(Solid("cylinder", (r_ua, L_ua), (0.0, 0.0, -L_ua / 2)),)),
            Segment(f"{side}_forearm", fore_m, com=(0.0, 0.0, fore_z), inertia=fore_i,
                    solids=(Solid("cylinder", (_cylinder_radius(fore_m, L_fa + L_hand), L_fa + L_hand),
                                  (0.0, 0.0, -(L_fa + L_hand) / 2)),)),
        ]
        # [choice] the hanging upper arm just clears the trunk box
        joints += [
            RevoluteJoint(f"{side}_shoulder_pitch", "trunk", f"{side}_upper_arm",
                          (0.0, sign * (chest_width / 2 + r_ua), shoulder - trunk_z), Y),
            RevoluteJoint(f"{side}_elbow", f"{side}_upper_arm", f"{side}_forearm", (0.0, 0.0, -L_ua), Y),
        ]
    return Description(f"human_{sex}_{height:g}m_{mass:g}kg", segments, joints)


def soles(height: float, mass: float, sex: str) -> tuple[Sole, Sole]:
    """Rectangular soles heel to toe tip (de Leva's foot length), FOOT_WIDTH_RATIO x stature wide,
    ANKLE_HEIGHT_RATIO x stature below the ankle."""
    height, mass, sex = check_person(height, mass, sex)
    L_foot = segment_parameters("foot", height, mass, sex)[0]
    center = ((0.5 - ANKLE_FROM_HEEL_RATIO) * L_foot, 0.0, -ANKLE_HEIGHT_RATIO * height)
    width = FOOT_WIDTH_RATIO * height
    return (Sole("right_foot", "right_foot", center, L_foot, width),
            Sole("left_foot", "left_foot", center, L_foot, width))


def human_model(height: float, mass: float, sex: str, *, q_reference=None, k=None, b=None) -> FlierModel:
    """A person of stature `height` (m), body mass `mass` (kg) and sex "male" or "female" on the
    paper humanoid's 18 joints (q1..q18 in its order and names).

    The reference posture is q_reference, default the paper humanoid's "stand" (knees bent
    0.1 rad); the PD gains k, b default to gains that hold that posture
    (`flier_model.urdf_setup.holding_gains`: 30 times the gravity moment each joint holds,
    critically damped), since the paper's Table 3 gains are for its 70.5 kg robot.

    Raises:
        ValueError: height outside 1.0..2.3 m, mass outside 20..250 kg, non-finite, or a sex
            other than "male"/"female"; the message names the value and the fix.
    """
    from ..urdf_setup import holding_gains

    height, mass, sex = check_person(height, mass, sex)
    desc = description(height, mass, sex)
    q_ref = STAND_POSTURE if q_reference is None else q_reference
    model = FlierModel.from_description(desc, soles=soles(height, mass, sex), q_reference=q_ref,
                                        joint_labels=JOINT_LABELS, k=k, b=b)
    if k is None or b is None:
        k_rule, b_rule = holding_gains(model, model.q_reference)
        model.k = model.k if k is not None else k_rule
        model.b = model.b if b is not None else b_rule
    return model


# POSTURES (imported): the paper humanoid's named postures, which the person shares (Human.fmu carries them)
__all__ = [
    "DE_LEVA",
    "POSTURES",
    "SAMPLE_STATURE",
    "check_person",
    "description",
    "human_model",
    "segment_parameters",
    "soles",
]
