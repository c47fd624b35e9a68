"""Balance of a standing person on a moving deck, FMI-free: the extrapolated centre of mass
relative to the deck and its margin inside the support polygon, a stance people use at sea, and
Posture.fmu's gains scaled to the person (docs/operability-people.md gives the sources).

Extrapolated centre of mass (Hof, Gazendam & Sinke 2005, J. Biomech. 38:1-8), relative to the
deck and along its gravito-inertial vertical [choice]: with r the mass centre from the deck
frame's origin and v its velocity relative to the deck (both in deck axes: the deck surface is
the frame's xy plane), l = r_z its height above the deck, G the gravito-inertial acceleration
g - a_D (a_D the acceleration of the deck point under the mass centre) in deck axes and
omega0 = sqrt(-G_z / l),

    XcoM = r_xy + v_xy / omega0 + l G_xy / (-G_z).

On a still, level deck this is Hof's x + v / omega0. The last term is where the gravito-inertial
vertical through the mass centre meets the deck: a body leaning into a sustained deck
acceleration (or standing upright on a tilted deck) is in balance with its XcoM there, over its
soles, as Hof's condition asks of a body on still ground. An XcoM outside the soles' convex hull
means the body cannot stop its fall over that edge with its feet where they are: a step or a
handhold is needed.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from flier_model.objects import rpy_to_matrix
from flier_model.spatial import GRAVITY, cross

MIN_HEIGHT = 0.05   # m: a mass centre lower than this is lying, not standing: no XcoM

# [choice] The stance at sea. Width: the gap between the feet's inner edges, 0.30 m, the widest
# of the three stances (5, 17, 30 cm) crew members of R/V Atlantis stood in at sea in Stoffregen,
# Villard & Yu 2009 (Aviat. Space Environ. Med. 80:1039), with the least sway; Graham's
# sideways l/h = 0.25 at h = 0.91 m is a half-base of 0.23 m, about this stance's outer edges.
# Toe-out: 7 deg each foot, half the 14 deg between the feet of McIlroy & Maki 1997
# (Clin. Biomech. 12:66, preferred placement of the feet in quiet stance).
STANCE_WIDTH = 0.30            # m between the inner sole edges
STANCE_TOE_OUT = math.radians(7.0)   # rad, each foot, toes outward
STANCE_RANGES = {"width": (0.0, 0.6), "toe_out": (0.0, math.radians(30.0))}

# The paper humanoid's joints (1-based) the stance moves: hip yaw, hip roll, ankle pitch, ankle roll
RIGHT, LEFT = {"hip_yaw": 3, "hip_roll": 4, "ankle_pitch": 7, "ankle_roll": 8}, \
    {"hip_yaw": 9, "hip_roll": 10, "ankle_pitch": 13, "ankle_roll": 14}

# [choice] Posture.fmu's gains scaled to the person by m g h (h the mass centre's height above
# the soles): the lean PD is an inverted pendulum's, whose gravity stiffness is m g h (Winter et
# al. 1998, J. Neurophysiol. 80:1211: ankle stiffness about m g h; Peterka 2002, J.
# Neurophysiol. 88:1097: the active stiffness of his model in units of m g h). Each gain is the
# tested default of Posture.fmu (flier_model/posture.py GAINS, tuned for the paper humanoid, m g h =
# 640 N m/rad) times the person's m g h over the humanoid's: kp = 0.94 m g h, kd = 0.94 m g h s,
# the trunk PD likewise; tilt.gain and ankle.ki are ratios and stay.
SCALED_GAINS = ("ankle.kp", "ankle.kd", "trunk.kp", "trunk.kd")


def deck_relative(com, vcom, platform: dict, *, rotation=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(r, v, G): the mass centre from the deck frame's origin, its velocity relative to the
    deck and the gravito-inertial acceleration there, all in deck axes. `platform` holds the
    18 platform signals (world axes) as `platform.*` keys; `rotation`, if given, the deck's
    rotation matrix in the world (the rpy_to_matrix of its roll, pitch, yaw a caller already has)."""
    p = platform
    R = _deck_rotation(p) if rotation is None else rotation
    origin = np.array([p["platform.x"], p["platform.y"], p["platform.z"]])
    v0 = np.array([p["platform.vx"], p["platform.vy"], p["platform.vz"]])
    w = np.array([p["platform.wx"], p["platform.wy"], p["platform.wz"]])
    a0 = np.array([p["platform.ax"], p["platform.ay"], p["platform.az"]])
    alpha = np.array([p["platform.alphax"], p["platform.alphay"], p["platform.alphaz"]])
    d = np.asarray(com, dtype=float) - origin
    v_rel = np.asarray(vcom, dtype=float) - v0 - cross(w, d)
    a_deck = a0 + cross(alpha, d) + cross(w, cross(w, d))
    G = np.array([0.0, 0.0, -GRAVITY]) - a_deck
    return R.T @ d, R.T @ v_rel, R.T @ G


def extrapolated_com(com, vcom, platform: dict, *, rotation=None) -> tuple[np.ndarray, float] | None:
    """(XcoM in deck axes from the deck frame's origin (x, y), l the mass centre's height above
    the deck), or None when the body is not standing (l < MIN_HEIGHT or G not towards the deck).
    `rotation` as for deck_relative."""
    r, v, G = deck_relative(com, vcom, platform, rotation=rotation)
    l, g_n = r[2], -G[2]
    if l < MIN_HEIGHT or g_n <= 0.0:
        return None
    omega0 = math.sqrt(g_n / l)
    return r[:2] + v[:2] / omega0 + l * G[:2] / g_n, l


def _deck_rotation(platform: dict) -> np.ndarray:
    """The deck's rotation matrix in the world, from the platform signals' roll, pitch, yaw."""
    return rpy_to_matrix(platform["platform.roll"], platform["platform.pitch"], platform["platform.yaw"])


def convex_hull_2d(points) -> list[tuple[float, float]]:
    """The convex hull's vertices of a few points (k x 2), counter-clockwise, without collinear
    ones (Andrew's monotone chain). [choice, measured] Here rather than scipy's ConvexHull
    (Qhull): Posture.fmu asks it once a window for the soles' 8 corners, where Qhull took 0.4 to
    1.2 ms a call inside a run (its setup per call), this about 0.03 ms."""
    array = np.asarray(points, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ValueError("a support polygon's corners must be finite numbers")
    pts = sorted(set(map(tuple, array.tolist())))
    if len(pts) < 3:
        raise ValueError(f"a support polygon needs 3 corners not on one line; got {len(pts)} distinct points")

    def turn(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and turn(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    hull = lower[:-1] + upper[:-1]
    if len(hull) < 3:
        raise ValueError("a support polygon needs 3 corners not on one line; these are collinear")
    return hull


def support_margin(point, corners) -> float:
    """Signed distance (m) of `point` (x, y) inside the convex hull of `corners` (k x 2): > 0
    inside, < 0 outside (then the distance to the nearest edge's line, the worst one); NaN for a
    point that is not finite."""
    hull = convex_hull_2d(corners)
    x, y = float(point[0]), float(point[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        return math.nan
    margin = math.inf
    for (ax, ay), (bx, by) in zip(hull, hull[1:] + hull[:1]):
        ex, ey = bx - ax, by - ay   # counter-clockwise: the inside is to the left of each edge
        margin = min(margin, (ex * (y - ay) - ey * (x - ax)) / math.hypot(ex, ey))
    return margin


def sole_corners_in_deck(model, data, q_pin, platform: dict, soles, *, rotation=None) -> np.ndarray:
    """The corners (x, y in deck axes, from the deck frame's origin) of the soles `soles`
    (indices) after forward kinematics of q_pin (world) in `data`; `rotation` as for deck_relative."""
    p = platform
    R = _deck_rotation(p) if rotation is None else rotation
    origin = np.array([p["platform.x"], p["platform.y"], p["platform.z"]])
    pts = [R.T @ (data.oMf[f].translation - origin) for i in soles for f in model.corner_frame_ids[i]]
    return np.array(pts)[:, :2]


# -- the stance --------------------------------------------------------------------------------

def _sole_geometry(model, joints, heading_yaw: float = 0.0):
    """(corners (k x 3), the mass centre) of a posture in the first sole's frame turned by
    `heading_yaw` about its z (the stance's heading axes: the first sole is turned -toe_out)."""
    pm = model.pin_model
    data = pm.createData()
    q = model.neutral_q(joints)
    pin.framesForwardKinematics(pm, data, q)
    com = pin.centerOfMass(pm, data, q)
    sole = data.oMf[model.sole_frame_ids[0]]
    ref = pin.SE3(sole.rotation @ rpy_to_matrix(0.0, 0.0, heading_yaw), sole.translation).inverse()
    corners = np.array([ref.act(data.oMf[f].translation) for ids in model.corner_frame_ids for f in ids])
    return corners, ref.act(com)


def _right_sole_normal_y(model, joints) -> float:
    """The y component of the first (right) sole's normal in the trunk's frame (0: the two soles,
    mirror images of each other, are parallel)."""
    pm = model.pin_model
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, model.neutral_q(joints))
    return float(data.oMf[model.sole_frame_ids[0]].rotation[1, 2])


def stance_posture(model, base, *, width: float = STANCE_WIDTH, toe_out: float = STANCE_TOE_OUT) -> tuple:
    """The posture (q1..q18) of `base` (e.g. STAND_POSTURE, mirror-symmetric) with the feet
    `width` m apart (the gap between the inner sole edges at the heels, across the stance's
    heading), each turned `toe_out` rad outward (hip yaw), the legs splayed at the hips (hip
    roll), the soles parallel (ankle roll), and the body leaned at the ankles so that the mass
    centre is midway between the support polygon's front and back (equal margins fore and aft).

    On the paper humanoid's joint layout (its q numbering), which every human shares."""
    for key, value in (("width", width), ("toe_out", toe_out)):
        lo, hi = STANCE_RANGES[key]
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ValueError(f"stance {key} = {value:g} is outside [{lo:g}, {hi:g}] "
                             f"({'m between the inner sole edges' if key == 'width' else 'rad of toe-out per foot'})")
    base = np.array(base, dtype=float)
    base[RIGHT["hip_yaw"] - 1] -= toe_out
    base[LEFT["hip_yaw"] - 1] += toe_out
    n = len(model.corner_frame_ids[0])

    def posture(alpha, gamma, delta):
        out = base.copy()
        out[RIGHT["hip_roll"] - 1] -= alpha
        out[LEFT["hip_roll"] - 1] += alpha
        out[RIGHT["ankle_roll"] - 1] += gamma
        out[LEFT["ankle_roll"] - 1] -= gamma
        out[RIGHT["ankle_pitch"] - 1] += delta
        out[LEFT["ankle_pitch"] - 1] += delta
        return out

    def gap(alpha, gamma, delta):
        corners, _ = _sole_geometry(model, posture(alpha, gamma, delta), toe_out)
        return corners[n:, 1].min() - corners[:n, 1].max() - width

    def fore_aft(alpha, gamma, delta):   # the mass centre from the middle of the polygon's fore-aft extent
        corners, com = _sole_geometry(model, posture(alpha, gamma, delta), toe_out)
        return com[0] - 0.5 * (corners[:, 0].max() + corners[:, 0].min())

    x = np.zeros(3)   # alpha, gamma, delta
    for _ in range(30):   # the three conditions are nearly independent: sweeps converge geometrically
        before = x.copy()
        x[1] = brentq(lambda g: _right_sole_normal_y(model, posture(x[0], g, x[2])), x[0] - 0.3, x[0] + 0.3,
                      xtol=1e-13)
        x[0] = brentq(lambda a: gap(a, x[1], x[2]), -0.3, 0.6, xtol=1e-13)
        x[2] = brentq(lambda d: fore_aft(x[0], x[1], d), -0.3, 0.3, xtol=1e-13)
        if np.max(np.abs(x - before)) < 1e-11:
            break
    return tuple(float(v) for v in posture(*x))


def soles_heading(model, joints) -> float:
    """rad: the soles' heading (the mean of their x axes) from the first sole's x axis, about its
    normal, in the posture `joints` (0 for parallel soles). A flier placed with its first sole at
    heading yaw - soles_heading faces yaw: the stance's turned-out feet are symmetric about it."""
    pm = model.pin_model
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, model.neutral_q(joints))
    first = data.oMf[model.sole_frame_ids[0]].rotation
    mean = first.T @ np.sum([data.oMf[f].rotation[:, 0] for f in model.sole_frame_ids], axis=0)
    return math.atan2(mean[1], mean[0])


def mass_centre_height(model, joints) -> float:
    """m: the mass centre's height above the first sole's plane in the posture `joints`."""
    corners, com = _sole_geometry(model, joints)
    return float(com[2] - corners[:, 2].min())


def scaled_gains(model, joints, defaults: dict[str, float], reference_mgh: float) -> dict[str, float]:
    """Posture.fmu's SCALED_GAINS for the person `model` standing in `joints`: each default
    times the person's m g h over reference_mgh (module comment: SCALED_GAINS)."""
    mgh = pin.computeTotalMass(model.pin_model) * GRAVITY * mass_centre_height(model, joints)
    return {k: defaults[k] * mgh / reference_mgh for k in SCALED_GAINS}
