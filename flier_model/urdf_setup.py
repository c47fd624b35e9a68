"""Setting up a flier from a URDF of any convention (used by `FlierModel.from_urdf`).

A URDF says nothing about which way is up, which face of a foot is its sole, or how stiff the
joints are; this module decides them, each by one documented rule:

- **Fixed base**: a URDF whose root link is named `world` (the ROS/Gazebo way of fixing a robot
  to the world, e.g. example-robot-data's UR5) is refused: the flier's basic body must be free.
- **Up**: in the reference posture the body's up direction is the one from the mean of the sole
  centres to the whole-body mass centre (so a y-up model such as example-robot-data's
  `human.urdf` is recognised as y-up).
- **Sole frame**, per sole: an orientation given by the caller (`Sole.rpy`, `Sole.normal` or a
  non-identity `Sole.rotation`); else the face of the link's box that points down (against up)
  in the reference posture, the box being a collision `<box>`, or the bounding box of a
  collision STL mesh, or (when the link has no collision geometry) of its visual geometry;
  else the link frame. The face also gives the centre, and the length (its longer side, along
  x_S) and width when they are not given.
- **Check**: every sole must face the support when the body stands upright: its frame's z axis
  (out of the sole into the foot) within `UPRIGHT_TOLERANCE_DEG` of up, i.e. its outward
  normal within that angle of world -z. Otherwise `ValueError`, naming the sole, its normal
  and the fix.
- **Standing posture** (`standing_posture`): the smallest joint change (weighted least
  squares inside the joint limits, then minimum-norm Gauss-Newton) that makes every sole level and at one height and
  puts the mass centre over the centre of the soles; refused if it needs more than
  `MAX_POSTURE_CHANGE` rad in a joint.
- **Gains** (`holding_gains`): k_j = KAPPA m_j g l_j, b_j = 2 ZETA sqrt(k_j I_j), where m_j is the
  mass the joint holds in the standing posture (the side of the joint away from the soles: the
  subtree for an arm, everything but the subtree for a leg joint), l_j the distance of that
  mass's centre from the joint axis (at least `MIN_LEVER`), and I_j that side's moment of
  inertia about the axis. KAPPA = 30 makes every joint thirty times stiffer than the gravity
  moment m g l that would topple it (a gravity moment m g l sin(lean) bends the joint by at most
  sin(lean) / KAPPA rad), and ZETA = 1 damps it critically.
"""
from __future__ import annotations

import math
import re
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .spatial import GRAVITY

UPRIGHT_TOLERANCE_DEG = 10.0  # a sole's outward normal may be this far from world -z, upright
MAX_POSTURE_CHANGE = 0.35     # rad: the standing posture may differ this much per joint
KAPPA = 30.0                  # stiffness over the gravity moment m g l it must hold
ZETA = 1.0                    # damping ratio of each joint on its own
MIN_LEVER = 0.02              # m: the lever used for a mass centre (almost) on the joint axis
PRISMATIC_LENGTH = 0.1        # m: a prismatic joint holds its weight within KAPPA-th of this
NAMED_NORMALS = {f"{s}{a}": (1.0 if s in "+" else -1.0) * np.eye(3)[i]
                 for s in ("+", "-", "") for i, a in enumerate("xyz")}


# -- orientation helpers ---------------------------------------------------------------------
def rotation_from_normal(normal) -> np.ndarray:
    """R_LS of a sole whose outward normal (out of the foot, towards the ground) is `normal` in
    link axes: z_S = -normal; x_S is the link's x axis projected on the sole plane (its z axis
    when the normal is along x); y_S = z_S x x_S."""
    n = _normal_vector(normal)
    z = -n
    for axis in (np.eye(3)[0], np.eye(3)[2]):
        x = axis - (axis @ z) * z
        if np.linalg.norm(x) > 0.3:
            break
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _normal_vector(normal) -> np.ndarray:
    if isinstance(normal, str):
        key = normal.strip().lower()
        if key in NAMED_NORMALS:
            return NAMED_NORMALS[key].copy()
        try:
            normal = [float(x) for x in key.split(",")]
        except ValueError:
            raise ValueError(f"sole normal {normal!r}: use +x, -x, +y, -y, +z, -z or 'X,Y,Z'") from None
    n = np.asarray(normal, dtype=float).reshape(-1)
    if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-9:
        raise ValueError(f"sole normal {normal!r} is not a non-zero 3-vector")
    return n / np.linalg.norm(n)


# -- URDF text: root, geometry ---------------------------------------------------------------
def parse_urdf(text: str, name: str):
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"cannot read URDF {name!r}: {exc}") from exc


def root_link(robot) -> tuple[str, list]:
    """The root link's name and the joints that hang from it."""
    links = [link.get("name") for link in robot.findall("link")]
    children = {j.find("child").get("link") for j in robot.findall("joint") if j.find("child") is not None}
    roots = [name for name in links if name not in children]
    if not roots:
        raise ValueError("the URDF has no root link (every link is some joint's child)")
    root = roots[0]
    return root, [j for j in robot.findall("joint")
                  if j.find("parent") is not None and j.find("parent").get("link") == root]


def refuse_fixed_base(robot, name: str) -> None:
    """A fixed-base URDF (root link `world`, as ROS/Gazebo fix a robot) is not a flier."""
    root, joints = root_link(robot)
    if root.lower() == "world":
        held = ", ".join(f"{j.find('child').get('link')!r} by {j.get('type')} joint {j.get('name')!r}" for j in joints)
        raise ValueError(
            f"URDF {name!r} has a fixed base: its root link is {root!r}, which holds {held or 'nothing'}. "
            "A flier needs a floating base: the root link must be the free body itself (its 6 DOF become the "
            "basic body's), not the world. Remove the 'world' link and its joint if the robot is meant to move "
            "freely; a fixed-base arm cannot be built as a flier.")


@dataclass(frozen=True)
class Box:
    """A box in a link frame: centre, axes (columns of R), half extents; where it came from."""

    center: np.ndarray
    R: np.ndarray
    half: np.ndarray
    source: str


def link_boxes(robot, urdf_path: Path | None) -> dict[str, list[Box]]:
    """Per link: its collision boxes (a `<box>`, or the bounding box of an STL mesh); the visual
    ones for a link without collision geometry."""
    out: dict[str, list[Box]] = {}
    for link in robot.findall("link"):
        for kind in ("collision", "visual"):
            boxes = [b for el in link.findall(kind) if (b := _element_box(el, kind, urdf_path)) is not None]
            if boxes or link.findall(kind):
                break
        if boxes:
            out[link.get("name")] = boxes
    return out


def _floats(text: str | None, n: int, default: float) -> np.ndarray:
    if not text:
        return np.full(n, default)
    vals = [float(x) for x in text.split()]
    return np.array(vals if len(vals) == n else [vals[0]] * n)


def _element_box(el, kind: str, urdf_path: Path | None) -> Box | None:
    origin = el.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, 3, 0.0)
    rpy = _floats(origin.get("rpy") if origin is not None else None, 3, 0.0)
    R = pin.rpy.rpyToMatrix(*rpy)
    geom = el.find("geometry")
    if geom is None:
        return None
    box = geom.find("box")
    if box is not None:
        return Box(xyz, R, _floats(box.get("size"), 3, 0.0) / 2, f"{kind} box")
    mesh = geom.find("mesh")
    if mesh is not None and urdf_path is not None:
        path = resolve_mesh(mesh.get("filename", ""), urdf_path)
        if path is None or path.suffix.lower() != ".stl":
            return None
        try:
            lo, hi = stl_bounds(path)
        except (OSError, ValueError):
            return None
        scale = _floats(mesh.get("scale"), 3, 1.0)
        lo, hi = np.minimum(lo * scale, hi * scale), np.maximum(lo * scale, hi * scale)
        return Box(xyz + R @ ((lo + hi) / 2), R, (hi - lo) / 2, f"{kind} mesh {path.name} (bounding box)")
    return None


def resolve_mesh(filename: str, urdf_path: Path) -> Path | None:
    """A mesh file name of a URDF (package://PKG/..., file://..., or relative) on disk, looked up
    next to the URDF and in its parent folders (no ROS needed)."""
    if filename.startswith("file://"):
        p = Path(filename[7:])
        return p if p.is_file() else None
    rel = filename[10:] if filename.startswith("package://") else filename
    if not filename.startswith("package://"):
        p = (urdf_path.parent / rel)
        return p if p.is_file() else None
    pkg, _, rest = rel.partition("/")
    for folder in urdf_path.resolve().parents:
        for candidate in (folder / rel, folder / rest if folder.name == pkg else None):
            if candidate is not None and candidate.is_file():
                return candidate
    return None


def stl_bounds(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (min, max corners) of a binary or ASCII STL file."""
    data = path.read_bytes()
    if len(data) >= 84:
        n = struct.unpack("<I", data[80:84])[0]
        if len(data) == 84 + 50 * n and n > 0:
            tri = np.frombuffer(data[84:], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
            v = tri["v"].reshape(-1, 3).astype(float)
            return v.min(axis=0), v.max(axis=0)
    v = np.array([[float(x) for x in m.groups()] for m in re.finditer(
        rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", data)])
    if v.size == 0:
        raise ValueError(f"{path}: not an STL file")
    return v.min(axis=0), v.max(axis=0)


# -- soles -----------------------------------------------------------------------------------
def _link_placements(pm: pin.Model, q: np.ndarray) -> pin.Data:
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, q)
    pin.centerOfMass(pm, data, q)
    return data


def _up(com: np.ndarray, points: list[np.ndarray], fallback: np.ndarray) -> np.ndarray:
    u = com - np.mean(points, axis=0)
    return u / np.linalg.norm(u) if np.linalg.norm(u) > 1e-6 else fallback


def resolve_soles(pm: pin.Model, robot, urdf_path: Path | None, soles, q: np.ndarray) -> list:
    """Complete every sole (orientation, centre, length, width) by the rules of this module."""
    for s in soles:
        if not pm.existBodyName(s.link):
            raise ValueError(f"sole {s.name!r}: link {s.link!r} is not in the model")
    data = _link_placements(pm, q)
    frames = {s.link: data.oMf[pm.getBodyId(s.link)] for s in soles}
    boxes = link_boxes(robot, urdf_path) if robot is not None else {}
    # up: from the soles to the mass centre; the soles' centres are not known yet, so start from
    # the links' origins and repeat with the faces found until they do not change
    points = [frames[s.link].translation for s in soles]
    chosen = None
    for _ in range(5):
        up = _up(data.com[0], points, np.array([0.0, 0.0, 1.0]))
        out = _resolve_with_up(soles, frames, boxes, up)
        if out == chosen:
            break
        chosen = out
        points = [frames[s.link].act(np.array(s.center)) for s in out]
    return out


def _resolve_with_up(soles, frames, boxes, up) -> list:
    import dataclasses

    out = []
    for s in soles:
        R_given = s.orientation_given()
        R = np.array(s.rotation, dtype=float)
        if R_given:
            outward = -R[:, 2]
        else:
            outward = -(frames[s.link].rotation.T @ up)
        face = _down_face(boxes.get(s.link, []), outward, None if not R_given else R)
        if face is not None:
            f_center, f_R, f_len, f_wid, source = face
            R_new = R if R_given else f_R
            center = s.center if s.center is not None else tuple(float(x) for x in f_center)
            length = s.length if s.length is not None else f_len
            width = s.width if s.width is not None else f_wid
            how = f"{'given' if R_given else 'from the ' + source}"
        else:
            R_new, center, length, width = R, s.center if s.center is not None else (0.0, 0.0, 0.0), s.length, s.width
            how = "given" if R_given else "the link frame"
            if length is None or width is None:
                raise ValueError(f"sole {s.name!r}: link {s.link!r} has no collision box or STL mesh to take the "
                                 "sole's length and width from; give them (NAME:LINK:LENGTH:WIDTH)")
        if not (length > 0 and width > 0):
            raise ValueError(f"sole {s.name!r}: length and width must be > 0 m, got {length} x {width}")
        out.append(dataclasses.replace(s, center=tuple(float(x) for x in center), length=float(length),
                                       width=float(width),
                                       rotation=tuple(tuple(float(x) for x in row) for row in R_new),
                                       rpy=None, normal=None, how=how))
    return out


def _down_face(boxes: list[Box], outward: np.ndarray, R_given: np.ndarray | None):
    """The box face whose outward normal is closest to `outward` (link axes): its centre, the
    sole rotation it implies, its length and width along that rotation's x and y, the source."""
    best = None
    for box in boxes:
        for a in range(3):
            for sgn in (1.0, -1.0):
                n = sgn * box.R[:, a]
                score = n @ outward
                centre = box.center + sgn * box.half[a] * box.R[:, a]
                key = (round(score, 6), centre @ outward)
                if best is None or key > best[0]:
                    best = (key, box, a, sgn, centre)
    if best is None:
        return None
    _, box, a, sgn, centre = best
    others = [i for i in range(3) if i != a]
    if R_given is None:
        i_long = max(others, key=lambda i: box.half[i])
        z = -sgn * box.R[:, a]
        x = box.R[:, i_long]
        R = np.column_stack([x, np.cross(z, x), z])
    else:
        R = R_given

    def extent_along(axis):
        """Length (m) of the face's projection onto a unit axis."""
        return float(2 * sum(box.half[i] * abs(axis @ box.R[:, i]) for i in others))

    return centre, R, extent_along(R[:, 0]), extent_along(R[:, 1]), box.source


def sole_placements(pm: pin.Model, data: pin.Data, soles) -> list[pin.SE3]:
    return [data.oMf[pm.getBodyId(s.link)] * pin.SE3(np.array(s.rotation, dtype=float), np.array(s.center, dtype=float))
            for s in soles]


def check_soles_face_support(pm: pin.Model, soles, q: np.ndarray, posture: str) -> None:
    """Refuse a sole that does not face the support with the body upright (see module doc)."""
    data = _link_placements(pm, q)
    oM = sole_placements(pm, data, soles)
    up = _up(data.com[0], [M.translation for M in oM], np.array([0.0, 0.0, 1.0]))
    # world axes of the upright body: rotate `up` onto +z (yaw is irrelevant to the angles)
    for s, M in zip(soles, oM):
        z_S = M.rotation[:, 2]
        angle = math.degrees(math.acos(np.clip(z_S @ up, -1.0, 1.0)))
        if angle > UPRIGHT_TOLERANCE_DEG:
            n_link = -np.array(s.rotation, dtype=float)[:, 2]
            R_up = _rotation_onto_z(up)
            n_world = R_up @ -z_S
            down_link = data.oMf[pm.getBodyId(s.link)].rotation.T @ -up
            i = int(np.argmax(np.abs(down_link)))
            axis = ("+" if down_link[i] > 0 else "-") + "xyz"[i]
            off = math.degrees(math.acos(min(1.0, abs(down_link[i]))))
            hint = (f" (here normal={axis}: that link axis points {off:.1f} deg from straight down)"
                    if off <= UPRIGHT_TOLERANCE_DEG else "")
            raise ValueError(
                f"sole {s.name!r} on link {s.link!r} ({s.how}) does not face the support: standing upright in the "
                f"{posture} posture (up = from the soles to the mass centre), its outward normal points "
                f"({n_world[0]:+.3f}, {n_world[1]:+.3f}, {n_world[2]:+.3f}) in world axes, {angle:.1f} deg from "
                f"straight down (-z; tolerance {UPRIGHT_TOLERANCE_DEG:g} deg); in link axes it is "
                f"({n_link[0]:+.3f}, {n_link[1]:+.3f}, {n_link[2]:+.3f}). Give the sole's orientation in the link "
                f"(--sole ...:normal=AXIS with the link axis that points down out of the sole{hint}, or :rpy=R,P,Y; "
                f"Sole(normal=...) or Sole(rpy=...) in Python), or put the sole on a different link.")


def _rotation_onto_z(u: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector u onto +z."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(u, z)
    s, c = np.linalg.norm(axis), float(u @ z)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return pin.exp3(axis / s * math.atan2(s, c))


# -- reference posture -----------------------------------------------------------------------
def srdf_posture(pm: pin.Model, srdf: str | Path, name: str) -> np.ndarray:
    """The joint angles of the SRDF group state `name` (e.g. Talos' "half_sitting")."""
    srdf = Path(srdf)
    if not srdf.is_file():
        raise ValueError(f"SRDF file {str(srdf)!r} does not exist")
    m = pm.copy()
    try:
        pin.loadReferenceConfigurations(m, str(srdf), False)
    except Exception as exc:  # Pinocchio raises bare RuntimeError on bad XML
        raise ValueError(f"cannot read SRDF {str(srdf)!r}: {exc}") from exc
    names = sorted(entry.key() for entry in m.referenceConfigurations)
    if name not in names:
        raise ValueError(f"SRDF {srdf.name!r} has no group state {name!r} for this model; it has {names}")
    return np.array(m.referenceConfigurations[name], dtype=float)[7:]


def standing_posture(model, joints: np.ndarray) -> np.ndarray:
    """Joint angles near `joints` with every sole level and at one height and the mass centre
    over the centre of the soles (the body's orientation is free), inside the joint limits.
    Raises ValueError when that needs more than MAX_POSTURE_CHANGE rad in some joint or no
    such posture is found."""
    from scipy.optimize import least_squares

    pm = model.pin_model
    data = pm.createData()
    q0 = model.neutral_q(joints)
    # start upright: the body turned so that up (soles to mass centre) is world +z
    pin.framesForwardKinematics(pm, data, q0)
    up = _up(pin.centerOfMass(pm, data, q0), [data.oMf[f].translation for f in model.sole_frame_ids],
             np.array([0.0, 0.0, 1.0]))
    q0[3:7] = pin.Quaternion(_rotation_onto_z(up)).coeffs()

    def conditions(q, with_jacobian=False):
        """Sole tilts (x, y of z_S), sole heights relative to the first, mass centre over the
        centre of the soles (x, y); and their Jacobian in Pinocchio's tangent space at q."""
        pin.computeJointJacobians(pm, data, q)
        pin.updateFramePlacements(pm, data)
        soles = [data.oMf[f] for f in model.sole_frame_ids]
        r = [x for M in soles for x in (M.rotation[0, 2], M.rotation[1, 2])]
        r += [M.translation[2] - soles[0].translation[2] for M in soles[1:]]
        centre = np.mean([M.translation for M in soles], axis=0)
        com = pin.centerOfMass(pm, data, q, False)
        r = np.concatenate([r, com[:2] - centre[:2]])
        if not with_jacobian:
            return r
        Js = [pin.getFrameJacobian(pm, data, f, pin.LOCAL_WORLD_ALIGNED) for f in model.sole_frame_ids]
        rows = []
        for M, J in zip(soles, Js):  # d z_S = w x z_S
            rows += list((-pin.skew(M.rotation[:, 2]) @ J[3:])[:2])
        rows += [J[2] - Js[0][2] for J in Js[1:]]
        J_com = pin.jacobianCenterOfMass(pm, data, q, False)
        rows += list((J_com - np.mean([J[:3] for J in Js], axis=0))[:2])
        return r, np.array(rows)

    # x: displacement from q0 in Pinocchio's tangent space; the base's translation and yaw do
    # not enter the conditions (a small weight keeps them at zero), its tilt is nearly free.
    weights = np.concatenate([np.full(6, 1e-3), np.ones(model.n)])
    WEIGHT = 1e3  # conditions (rad, m) over joint change (rad)
    lo = np.concatenate([np.full(6, -np.inf), pm.lowerPositionLimit[7:] - q0[7:]])
    hi = np.concatenate([np.full(6, np.inf), pm.upperPositionLimit[7:] - q0[7:]])
    lo, hi = np.minimum(lo, -1e-12), np.maximum(hi, 1e-12)  # a reference posture on a limit stays feasible

    def residuals(x):
        return np.concatenate([WEIGHT * conditions(pin.integrate(pm, q0, x)), weights * x])

    def jac(x):
        _, J = conditions(pin.integrate(pm, q0, x), True)
        return np.vstack([WEIGHT * J @ pin.dIntegrate(pm, q0, x, pin.ARG1), np.diag(weights)])

    sol = least_squares(residuals, np.zeros(pm.nv), jac=jac, bounds=(lo, hi), xtol=1e-12, ftol=1e-12, gtol=1e-12,
                        max_nfev=200)
    x = sol.x
    # polish: the conditions exactly, by minimum-norm Gauss-Newton steps in the joints that are
    # not on a limit (and the base's tilt)
    q = pin.integrate(pm, q0, x)
    free = (x > lo + 1e-9) & (x < hi - 1e-9)
    for _ in range(20):
        r, J = conditions(q, True)
        if np.max(np.abs(r)) < 1e-12:
            break
        J[:, ~free] = 0.0
        q = pin.integrate(pm, q, -np.linalg.pinv(J, rcond=1e-10) @ r)
    r = conditions(q)
    if np.max(np.abs(r)) > 1e-8:
        raise ValueError(f"no standing posture near the reference one: with the soles level and the mass centre over "
                         f"them a residual of {np.max(np.abs(r)):.2e} (m or rad) is left; give the posture "
                         "(q_reference, or an SRDF group state)")
    change = q[7:] - q0[7:]
    if change.size == 0:  # a single rigid body: nothing to change
        return q[7:].copy()
    worst = int(np.argmax(np.abs(change)))
    if abs(change[worst]) > MAX_POSTURE_CHANGE:
        raise ValueError(f"the standing posture needs joint {model.joint_names[worst]!r} changed by "
                         f"{change[worst]:+.3f} rad from the reference posture (at most {MAX_POSTURE_CHANGE} rad); "
                         "give a posture in which the body stands (q_reference, or an SRDF group state)")
    return q[7:].copy()


# -- gains -----------------------------------------------------------------------------------
def holding_gains(model, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PD gains (k in N m/rad, b in N m s/rad) that hold the posture `joints` (see module doc)."""
    pm = model.pin_model
    data = pm.createData()
    q = model.neutral_q(joints)
    pin.forwardKinematics(pm, data, q)
    pin.computeJointJacobians(pm, data, q)
    nj = pm.njoints
    mass = np.array([pm.inertias[j].mass for j in range(nj)])
    com = [data.oMi[j].act(pm.inertias[j].lever) for j in range(nj)]
    inertia = [data.oMi[j].rotation @ pm.inertias[j].inertia @ data.oMi[j].rotation.T for j in range(nj)]
    subtree = [set() for _ in range(nj)]
    for j in range(nj - 1, 0, -1):
        subtree[j].add(j)
        if pm.parents[j] > 0:
            subtree[pm.parents[j]] |= subtree[j]
    sole_joints = {pm.frames[f].parentJoint for f in model.sole_frame_ids}
    k = np.zeros(model.n)
    b = np.zeros(model.n)
    for j in range(2, nj):
        sub = subtree[j]
        holds_sole = bool(sub & sole_joints)
        part = [i for i in range(1, nj) if (i in sub) != holds_sole and mass[i] > 0]
        m = float(sum(mass[i] for i in part))
        if m <= 0:
            continue
        c = sum(mass[i] * com[i] for i in part) / m
        col = pin.getJointJacobian(pm, data, j, pin.WORLD)[:, pm.joints[j].idx_v]
        v_o, w = col[:3], col[3:]
        if np.linalg.norm(w) > 0.5:  # revolute: lever and moment of inertia about the axis
            lever = max(float(np.linalg.norm(v_o + np.cross(w, c))), MIN_LEVER)
            I = sum(w @ inertia[i] @ w + mass[i] * float(np.linalg.norm(v_o + np.cross(w, com[i]))) ** 2 for i in part)
            k[j - 2] = KAPPA * m * GRAVITY * lever
        else:  # prismatic
            I = m
            k[j - 2] = KAPPA * m * GRAVITY / PRISMATIC_LENGTH
        b[j - 2] = 2.0 * ZETA * math.sqrt(k[j - 2] * max(I, 1e-9))
    return k, b
