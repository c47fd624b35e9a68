"""Soft contact of every body part with the object's surface (docs/method.md §9).

The rigid contact of the paper (contact.py) is kept for the soles. Every other part of the
body meets the object through compliant spheres fixed on its links: a box segment carries a
sphere in each of its eight corners (inset by the radius, so the spheres touch the box's faces),
a cylinder one at each end, a sphere itself; a URDF link its collision geometry the same way (boxes, cylinders,
capsules, spheres; a mesh by its bounding box). The object's surface is its whole plane z_O = 0:
the support region (objects.py) says where a rigid sole can stand, not where a falling body
stops [choice].

Force on a sphere of radius r whose centre is at height z above the plane (penetration
delta = r - z > 0), at its lowest point c, with u the velocity of the body's material point at c
relative to the object's material point there and n the plane's normal:

    normal     F_n = k delta^p (1 + alpha delta_dot)_+          (Hunt and Crossley, 1975)
    friction   F_t = -mu F_n u_t / sqrt(|u_t|^2 + v_s^2)        (regularised Coulomb)

with delta_dot = -n.u, u_t = u - (n.u) n. Hunt-Crossley's damping vanishes with the
penetration, so the force is continuous at touch-down and never pulls (the clamp acts only
when the surface separates faster than 1/alpha). Its coefficient of restitution for a mass
striking at speed v_in, with gravity negligible during the contact, follows from
m v dv/d delta = -k delta^p (1 + alpha v) integrated in and out:

    alpha v_in - ln(1 + alpha v_in) = -alpha v_out - ln(1 - alpha v_out),   e = v_out / v_in

(`SoftContactLaw.restitution`). The generalised force is sum_i J_i^T f_i over the touching
spheres, J_i the Jacobian of the material point c_i.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from .contact_modes import ContactMode, ForceInputs
from .model import FlierModel
from .objects import ObjectKinematics, SupportRegion
from .spatial import GRAVITY

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class SoftContactLaw:
    """Hunt-Crossley normal force and regularised Coulomb friction [choice, defaults below].

    Defaults: k = 3e6 N/m^1.5 with p = 1.5 (Hertz's exponent) lets a 70 kg body rest on its
    side on about ten spheres at about 1 mm each (one sphere alone would carry its whole
    weight at (m g / k)^(1/p) = 3.8 mm); alpha = 1 s/m gives e = 0.58 at 1 m/s; mu = 0.6
    (shoe or clothing on a steel deck); v_s = 0.01 m/s, below which friction grows linearly
    with the slip speed.
    """

    stiffness: float = 3.0e6      # k, N/m^p
    exponent: float = 1.5         # p
    dissipation: float = 1.0      # alpha, s/m
    friction: float = 0.6         # mu
    slip_speed: float = 0.01      # v_s, m/s

    def __post_init__(self):
        for name in ("stiffness", "exponent", "slip_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"soft contact {name} must be > 0, got {getattr(self, name)}")
        for name in ("dissipation", "friction"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"soft contact {name} must be >= 0, got {getattr(self, name)}")

    @classmethod
    def sinking(cls, weight: float, sink: float, **kw) -> "SoftContactLaw":
        """The law whose stiffness lets one sphere carry `weight` (N) at `sink` (m)."""
        exponent = kw.pop("exponent", cls.exponent)
        return cls(stiffness=weight / sink ** exponent, exponent=exponent, **kw)

    def normal_force(self, delta, delta_dot):
        """F_n (N) for penetration delta (m) and its rate (m/s); zero out of contact."""
        delta = np.maximum(delta, 0.0)
        return self.stiffness * delta ** self.exponent * np.maximum(1.0 + self.dissipation * delta_dot, 0.0)

    def static_penetration(self, load: float) -> float:
        """Penetration (m) of one sphere carrying `load` (N) at rest."""
        return (load / self.stiffness) ** (1.0 / self.exponent)

    def restitution(self, v_in: float) -> float:
        """Coefficient of restitution of an impact at v_in (m/s), gravity neglected."""
        a = self.dissipation
        if a == 0:
            return 1.0
        x = a * v_in
        def f(y):
            return x - math.log1p(x) + y + math.log1p(-y)
        return brentq(f, 0.0, 1.0 - 1e-15) / x


@dataclass(frozen=True)
class ContactSphere:
    """A contact sphere fixed on a link: centre in the frame of the joint that moves it (m)."""

    link: str
    joint: int
    center: tuple[float, float, float]
    radius: float
    sole: int | None = None   # a sole's corner sphere: active only while that sole is compliant


@dataclass
class SoftContactResult:
    """The soft contact at one (t, q, v).

    generalized_force: sum J_i^T f_i (nv); force, torque: total wrench on the flier, world
    axes, torque about the object frame's origin (N, N m); touching: links with a touching
    sphere; points, forces: contact points and forces of the touching spheres (world);
    penetration: the deepest penetration (m, 0 out of contact).
    """

    generalized_force: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    touching: tuple[str, ...]
    points: np.ndarray
    forces: np.ndarray
    penetration: float
    spheres: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # index of each touching sphere
    velocities: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # their slip velocities u (world)


class SoftContact(ContactMode):
    """The soft-contact spheres of one model and their law (constant, like FlierModel), a contact
    mode (contact_modes.py) that applies the spheres' forces; it arms no events of its own.

    Args:
        model: the flier.
        spheres: the contact spheres.
        law: the force law.
    """

    def __init__(self, model: FlierModel, spheres, law: SoftContactLaw = SoftContactLaw()):
        self.model = model
        self.law = law
        self.spheres = tuple(spheres)
        if not self.spheres:
            raise ValueError(f"model {model.name!r}: no soft contact spheres")
        keys = sorted({(s.joint, -1 if s.sole is None else s.sole) for s in self.spheres})
        # spheres grouped by joint (and sole), for one matrix product per group
        self._groups = []
        for j, sole in keys:
            mine = [s for s in self.spheres if s.joint == j and (-1 if s.sole is None else s.sole) == sole]
            self._groups.append((j, np.array([s.center for s in mine]), np.array([s.radius for s in mine]),
                                 tuple(s.link for s in mine), None if sole < 0 else sole))
        self._first = np.cumsum([0] + [len(g[2]) for g in self._groups])[:-1]  # each group's first sphere
        # a sole's corner spheres sit one radius above its corners: the sole normal in joint axes
        self._sole_normal = {i: model.pin_model.frames[fid].placement.rotation[:, 2]
                             for i, fid in enumerate(model.sole_frame_ids)}
        self.radius = np.concatenate([g[2] for g in self._groups])
        self.links = tuple(name for g in self._groups for name in g[3])
        self.sole_of = np.concatenate([[-1 if g[4] is None else g[4]] * len(g[2]) for g in self._groups])

    @classmethod
    def of_model(cls, model: FlierModel, law: SoftContactLaw = SoftContactLaw(), *,
                 radius: float = 0.02) -> "SoftContact":
        """Spheres from the model's segment solids (built-in models) or its URDF collision
        geometry. The feet's bottoms are left out (the rigid soles are there: see
        _above_the_soles); each sole's four corners carry small spheres that act only while that
        sole's contact is compliant (`evaluate(..., soft_soles=...)`: the elastic-layer support)."""
        if model.description is not None:
            spheres = _spheres_of_description(model, radius)
        elif model.urdf_text:
            spheres = _spheres_of_urdf(model, radius)
        else:
            raise ValueError(f"model {model.name!r} has neither segment solids nor URDF collision geometry")
        return cls(model, _above_the_soles(model, spheres) + _sole_spheres(model), law)

    def applied_force(self, inputs: ForceInputs) -> np.ndarray:
        return self.result(inputs).generalized_force

    def result(self, inputs: ForceInputs) -> SoftContactResult:
        """The spheres' forces at `inputs` (see `evaluate`); the rigid contacts' corners stand aside."""
        held = {i: c.corners for i, c in enumerate(inputs.contacts) if c is not None}
        return self.evaluate(inputs.data, inputs.obj, inputs.compliant, inputs.walls, inputs.support, held)

    def kernel_covers(self, contacts, walls) -> bool:
        """kernel.cpp transcribes `evaluate` on the support plane with its region and held
        corners, not walls: with walls the Python reference evaluates."""
        return not walls

    def sphere_centers(self, data: pin.Data) -> np.ndarray:
        """World centres (K x 3) of every sphere; needs forwardKinematics done."""
        out = []
        for j, centers, _, _, _ in self._groups:
            M = data.oMi[j]
            out.append(M.translation + centers @ M.rotation.T)
        return np.vstack(out)

    def evaluate(self, data: pin.Data, obj: ObjectKinematics, soft_soles=frozenset(), walls=(),
                 support: SupportRegion = SupportRegion.plane(), held=None) -> SoftContactResult:
        """Forces at the state of `data` (forwardKinematics(q, v) and computeJointJacobians
        done); `walls` (objects.Wall) are met as the support surface is.

        A sole's corner spheres act where its rigid contact does not: everywhere for the soles
        in `soft_soles` (compliant), and for the others on the walls and outside the `support`
        region, so that no part of a foot passes through the surface where it cannot stand;
        never at the corners a rigid contact holds (`held`: sole -> its contact's corners)."""
        held = held or {}
        pm = self.model.pin_model
        nv = self.model.nv
        # (a point of the plane, its normal, mu) in world: the support surface z_O = 0, then the walls
        surfaces = [(obj.p, obj.R[:, 2], self.law.friction)]
        surfaces += [(obj.to_world(np.asarray(w.point, dtype=float)), obj.R @ np.asarray(w.normal, dtype=float),
                      self.law.friction if w.friction is None else w.friction) for w in walls]
        everywhere = support == SupportRegion.plane()
        tau = np.zeros(nv)
        force, torque = np.zeros(3), np.zeros(3)
        points, forces, touching = [], [], []
        deepest = 0.0
        law = self.law
        indices, slips = [], []
        for (g, (j, centers, radii, links, sole)), (k, (p0, n, mu)) in itertools.product(enumerate(self._groups),
                                                                                          enumerate(surfaces)):
            rigid_sole = sole is not None and sole not in soft_soles
            if rigid_sole and k == 0 and everywhere:
                continue
            M = data.oMi[j]
            P = M.translation + centers @ M.rotation.T
            delta = radii - (P - p0) @ n
            if rigid_sole and k == 0:  # only where the rigid sole cannot stand: its corners outside
                corners = P - np.outer(radii, M.rotation @ self._sole_normal[sole])
                delta[[support.contains(obj.to_object(c)) for c in corners]] = 0.0
                delta[sorted(held.get(sole, ()))] = 0.0  # its spheres are in corner order
            hit = np.nonzero(delta > 0)[0]
            if hit.size == 0:
                continue
            vj = pin.getVelocity(pm, data, j, LWA)
            C = P[hit] - np.outer(radii[hit], n)                  # lowest points of the spheres
            r = C - M.translation
            v_body = vj.linear + np.cross(vj.angular, r)
            v_obj = obj.v + np.cross(obj.w, C - obj.p)
            u = v_body - v_obj
            un = u @ n
            fn = law.normal_force(delta[hit], -un)
            ut = u - np.outer(un, n)
            ft = -(mu * fn / np.sqrt(np.einsum("ij,ij->i", ut, ut) + law.slip_speed ** 2))[:, None] * ut
            f = np.outer(fn, n) + ft
            fsum = f.sum(axis=0)
            msum = np.cross(r, f).sum(axis=0)                    # about the joint origin
            J = pin.getJointJacobian(pm, data, j, LWA)
            tau += J[:3].T @ fsum + J[3:].T @ msum
            force += fsum
            torque += np.cross(C - obj.p, f).sum(axis=0)
            points.append(C)
            forces.append(f)
            touching.extend(links[i] for i in hit)
            indices.append(self._first[g] + hit)
            slips.append(ut)
            deepest = max(deepest, float(delta[hit].max()))
        return SoftContactResult(tau, force, torque, tuple(dict.fromkeys(touching)),
                                 np.vstack(points) if points else np.zeros((0, 3)),
                                 np.vstack(forces) if forces else np.zeros((0, 3)), deepest,
                                 np.concatenate(indices) if indices else np.zeros(0, dtype=int),
                                 np.vstack(slips) if slips else np.zeros((0, 3)))

    def sole_touch(self, result: SoftContactResult, i: int) -> tuple[frozenset[int], np.ndarray]:
        """Sole i's corner spheres in `result`: (the corners they touch at, numbered as the
        sole's corners; the rows of `result.points`/`forces`/`velocities` that are theirs)."""
        mine = np.nonzero(self.sole_of == i)[0]  # its four corner spheres, in corner order
        rows = np.nonzero(np.isin(result.spheres, mine))[0]
        corners = frozenset(int(np.searchsorted(mine, result.spheres[r])) for r in rows)
        return corners, rows

    def penetration_scale(self) -> float:
        """The penetration (m) at which one sphere carries the whole body's weight: how far a
        body part resting on the surface may sink (at rest it is shared, so less)."""
        return self.law.static_penetration(self.model.total_mass * GRAVITY)

    def impact_penetration_bound(self, drop: float) -> float:
        """The penetration (m) at which one sphere has stored the whole body's potential energy
        m g drop (without dissipation, k delta^(p+1) / (p+1)): no part of a body falling by
        `drop` can sink deeper, however it lands."""
        law = self.law
        energy = self.model.total_mass * GRAVITY * drop
        return ((law.exponent + 1) * energy / law.stiffness) ** (1.0 / (law.exponent + 1))


# -- geometry ------------------------------------------------------------------------------------
def _box_sphere_centers(center, size, radius, rotation=np.eye(3)) -> list[np.ndarray]:
    half = np.maximum(np.asarray(size, dtype=float) / 2 - radius, 0.0)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return [np.asarray(center, dtype=float) + rotation @ (s * half) for s in signs]


def _segment_spheres(radius_box: float, shape: str, size, center, rotation=np.eye(3)):
    """(centre in the link frame, radius) of the spheres of one solid."""
    if shape == "box":
        r = min(radius_box, min(size) / 2)
        return [(c, r) for c in _box_sphere_centers(center, size, r, rotation)]
    if shape in ("cylinder", "capsule"):
        r, length = size
        inset = 0.0 if shape == "capsule" else min(r, length / 2)
        axis = rotation @ np.array([0.0, 0.0, 1.0])
        half = max(length / 2 - inset, 0.0) if shape == "cylinder" else length / 2
        return [(np.asarray(center, dtype=float) + s * half * axis, r) for s in (-1.0, 1.0)]
    if shape == "sphere":
        return [(np.asarray(center, dtype=float), size[0])]
    return []


def _in_joint_frame(model: FlierModel, link: str, points_radii) -> list[ContactSphere]:
    pm = model.pin_model
    body = pm.frames[pm.getBodyId(link)]
    out = []
    for c, r in points_radii:
        p = body.placement.act(np.asarray(c, dtype=float))
        out.append(ContactSphere(link, int(body.parentJoint), tuple(float(x) for x in p), float(r)))
    return out


def _spheres_of_description(model: FlierModel, radius: float) -> list[ContactSphere]:
    out = []
    for seg in model.description.segments:
        if seg.mass == 0:
            continue
        for solid in seg.geometry():
            out += _in_joint_frame(model, seg.name, _segment_spheres(radius, solid.shape, solid.size, solid.center))
    return out


def _spheres_of_urdf(model: FlierModel, radius: float) -> list[ContactSphere]:
    """Collision geometry of the URDF (Pinocchio's geometry model, shapes from coal)."""
    import coal

    geom = pin.GeometryModel()
    try:
        pin.buildGeomFromUrdfString(model.pin_model, model.urdf_text, pin.GeometryType.COLLISION, geom)
    except (RuntimeError, ValueError):  # meshes that cannot be found: fall back to boxes from inertias
        geom = pin.GeometryModel()
    out = []
    pm = model.pin_model
    for obj in geom.geometryObjects:
        shape = obj.geometry
        link = pm.frames[obj.parentFrame].name if obj.parentFrame < len(pm.frames) else None
        M = pm.frames[obj.parentFrame].placement.inverse() * obj.placement if link else obj.placement
        R, p = M.rotation, M.translation
        if isinstance(shape, coal.Box):
            solids = _segment_spheres(radius, "box", 2 * np.asarray(shape.halfSide), p, R)
        elif isinstance(shape, coal.Cylinder):
            solids = _segment_spheres(radius, "cylinder", (shape.radius, 2 * shape.halfLength), p, R)
        elif isinstance(shape, coal.Capsule):
            solids = _segment_spheres(radius, "capsule", (shape.radius, 2 * shape.halfLength), p, R)
        elif isinstance(shape, coal.Sphere):
            solids = _segment_spheres(radius, "sphere", (shape.radius,), p, R)
        else:  # a mesh or another shape: its bounding box
            shape.computeLocalAABB()
            box = shape.aabb_local
            solids = _segment_spheres(radius, "box", np.asarray(box.max_) - np.asarray(box.min_),
                                      p + R @ np.asarray(box.center()), R)
        out += _in_joint_frame(model, link, solids) if link else []
    if not out:
        out = _spheres_from_inertias(model, radius)
    return out


def _spheres_from_inertias(model: FlierModel, radius: float) -> list[ContactSphere]:
    """Without collision geometry: the box of uniform density with each link's inertia."""
    out = []
    pm = model.pin_model
    for jid in range(1, pm.njoints):
        inertia = pm.inertias[jid]
        if inertia.mass <= 0:
            continue
        evals, evecs = np.linalg.eigh(inertia.inertia)
        # box with principal moments I_a = m (b^2 + c^2) / 12: squares of the sides
        s = np.clip(6.0 / inertia.mass * (evals.sum() - 2 * evals), 0.0, None)
        size = np.sqrt(s)
        link = next((f.name for f in pm.frames if f.type == pin.FrameType.BODY and f.parentJoint == jid), pm.names[jid])
        for c, r in _segment_spheres(radius, "box", size, inertia.lever, evecs):
            out.append(ContactSphere(link, jid, tuple(float(x) for x in c), float(r)))
    return out


FOOT_CLEARANCE = 0.005  # m: spheres reaching this close to a sole's plane above it belong to the foot


def _above_the_soles(model: FlierModel, spheres: list[ContactSphere]) -> list[ContactSphere]:
    """The spheres that are not the feet's own bottoms: a sphere whose centre, in some sole's
    frame (model's reference posture; a sole's own link moves with it, so for the foot this holds
    in every posture), lies over that sole's rectangle (widened by the radius) and reaches within
    FOOT_CLEARANCE of its plane or below is a foot box's corner or an ankle's bounding box, which
    the rigid sole carries."""
    pm = model.pin_model
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, model.neutral_q())
    keep = []
    for sph in spheres:
        p = data.oMi[sph.joint].act(np.asarray(sph.center))
        foot = False
        for sole, fid in zip(model.soles, model.sole_frame_ids):
            local = data.oMf[fid].actInv(p)
            if (local[2] - sph.radius < FOOT_CLEARANCE and abs(local[0]) <= sole.length / 2 + sph.radius
                    and abs(local[1]) <= sole.width / 2 + sph.radius):
                foot = True
                break
        if not foot:
            keep.append(sph)
    return keep


def _sole_spheres(model: FlierModel, radius: float = 0.005) -> list[ContactSphere]:
    """Small spheres at each sole's corners (the elastic-layer support), just above the sole."""
    pm = model.pin_model
    out = []
    for i, (sole, fid) in enumerate(zip(model.soles, model.sole_frame_ids)):
        frame = pm.frames[fid]
        for corner in sole.corners_in_sole():
            p = frame.placement.act(corner + np.array([0.0, 0.0, radius]))
            out.append(ContactSphere(sole.link, int(frame.parentJoint), tuple(float(x) for x in p), radius, i))
    return out
