"""The flier model: an immutable articulated body with its foot soles.

`FlierModel` is the constant part (Pinocchio's `Model`, the soles, names, default gains and
reference posture); everything that changes during a simulation lives in a separate state and
Pinocchio `Data` (see `simulator.py`), as in Pinocchio and MuJoCo.

Conventions, written once (a test pins them):
- Generalised position `q` is Pinocchio's: [p_WB (3), quaternion of the basic body B in world
  as (x, y, z, w), joint angles (n)]. The basic body frame B sits at the torso mass centre for
  the built-in models.
- Generalised velocity `v` is Pinocchio's: [linear velocity of B's origin, angular velocity of
  B, both in B axes (body twist), joint rates (n)]. Reported velocities are converted to world
  axes (see `results.base_report`).
- World frame W: z up, gravity -9.81 m/s^2 along z.
- A sole frame S: origin at the sole centre, x forward, y left, z the outward normal of the
  foot (pointing from the ground into the foot), so a flat foot on flat ground has z_S = z_W.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from .spatial import GRAVITY

# Corner numbering of every sole rectangle, in the sole frame (x forward, y left).
CORNER_NAMES = ("front_left", "front_right", "rear_right", "rear_left")
CORNER_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])
# Edges join consecutive corners: edge i runs from corner i to corner (i+1) % 4.
EDGE_NAMES = ("front", "right", "rear", "left")


IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class Sole:
    """A rectangular foot sole on a link.

    Args:
        name: contact name used in outputs, e.g. "right_foot".
        link: name of the link (URDF link / Pinocchio body frame) that carries the sole.
        center: sole centre in the link frame, m.
        length: extent along the sole x axis (forward), m.
        width: extent along the sole y axis (left), m.
        rotation: rotation R_LS of the sole frame S in the link frame L (3x3, columns x_S, y_S,
            z_S in link axes); identity when the link axes already are x forward, y left, z up.
        rpy: the same rotation as roll, pitch, yaw (rad; Pinocchio's / URDF's convention,
            R = Rz(yaw) Ry(pitch) Rx(roll)), instead of `rotation`.
        normal: the same as the sole's outward normal in link axes (the link axis that points
            out of the sole, down to the ground: "+x", "-x", "+y", "-y", "+z", "-z" or a 3-vector),
            instead of `rotation`; x_S is then the link's x axis projected on the sole (its z
            axis when the normal is along x).
        how: where the orientation came from (set by `FlierModel.from_urdf`; for messages).

    `FlierModel.from_urdf` fills what is left out (None, or an identity rotation with neither
    rpy nor normal) from the link's collision box (see `flier_model.urdf_setup`); other
    factories need center, length and width.
    """

    name: str
    link: str
    center: tuple[float, float, float] | None = None
    length: float | None = None
    width: float | None = None
    rotation: tuple[tuple[float, ...], ...] = IDENTITY
    rpy: tuple[float, float, float] | None = None
    normal: str | tuple[float, float, float] | None = None
    how: str = field(default="given", compare=False)

    def __post_init__(self):
        if self.rpy is not None and self.normal is not None:
            raise ValueError(f"sole {self.name!r}: give one of rotation, rpy, normal")
        if self.rpy is not None:
            rpy = np.asarray(self.rpy, dtype=float).reshape(-1)
            if rpy.shape != (3,) or not np.all(np.isfinite(rpy)):
                raise ValueError(f"sole {self.name!r}: rpy must be 3 finite angles (rad), got {self.rpy}")
            R = pin.rpy.rpyToMatrix(*rpy)
        elif self.normal is not None:
            from .urdf_setup import rotation_from_normal
            R = rotation_from_normal(self.normal)
        else:
            return
        given = np.array(self.rotation, dtype=float)
        if not (np.allclose(given, np.eye(3)) or np.allclose(given, R, atol=1e-9)):
            raise ValueError(f"sole {self.name!r}: give one of rotation, rpy, normal")
        object.__setattr__(self, "rotation", tuple(tuple(float(x) for x in row) for row in R))

    def orientation_given(self) -> bool:
        """Whether the caller gave the orientation (rpy, normal or a non-identity rotation)."""
        return (self.rpy is not None or self.normal is not None
                or not np.allclose(np.array(self.rotation, dtype=float), np.eye(3)))

    def rpy_in_link(self) -> np.ndarray:
        """The orientation of the sole frame in the link frame as roll, pitch, yaw (rad)."""
        return pin.rpy.matrixToRpy(np.array(self.rotation, dtype=float))

    def corners_in_sole(self) -> np.ndarray:
        """The 4 corners (4x3) in the sole frame, numbered as CORNER_NAMES."""
        if self.length is None or self.width is None or self.center is None:
            raise ValueError(f"sole {self.name!r}: centre, length and width are needed (only FlierModel.from_urdf "
                             "finds them from the link's geometry)")
        half = np.array([self.length / 2, self.width / 2])
        xy = CORNER_SIGNS * half
        return np.column_stack([xy, np.zeros(4)])


class FlierModel:
    """An articulated body with a floating basic body and rectangular foot soles.

    Build it with a factory: `FlierModel.from_urdf`, `FlierModel.from_description`, or a
    built-in model in `flier_model.models`. Treat it as immutable after construction.
    """

    def __init__(self, *, name: str, pin_model: pin.Model, soles: Sequence[Sole],
                 k: Sequence[float] | None = None, b: Sequence[float] | None = None,
                 q_reference: Sequence[float] | None = None, urdf_text: str | None = None,
                 joint_labels: Sequence[str] | None = None, description=None):
        if pin_model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ValueError("the model's first joint must be a free flyer (the basic body's 6 DOF)")
        for jid in range(2, pin_model.njoints):
            if pin_model.joints[jid].nq != 1 or pin_model.joints[jid].nv != 1:
                raise ValueError(f"joint {pin_model.names[jid]!r} is not 1-DOF (revolute/prismatic); "
                                 "only 1-DOF joints are supported")
        self.name = name
        pin_model.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY]), np.zeros(3))
        self.pin_model = pin_model
        self.urdf_text = urdf_text
        self.description = description
        self.nq, self.nv = pin_model.nq, pin_model.nv
        self.n = pin_model.nv - 6
        self.joint_names = tuple(pin_model.names[2:])
        self.joint_labels = tuple(joint_labels) if joint_labels else self.joint_names
        self.k = _vector(k, self.n, 100.0, "k")
        self.b = _vector(b, self.n, 5.0, "b")
        self.q_reference = _vector(q_reference, self.n, 0.0, "q_reference")
        if np.any(self.k < 0) or np.any(self.b < 0):
            raise ValueError("gains k and b must be non-negative (N m/rad, N m s/rad)")
        self.total_mass = float(sum(inertia.mass for inertia in pin_model.inertias))
        self.soles = tuple(soles)
        if not self.soles:
            raise ValueError("a flier needs at least one sole to make contact with")
        self.sole_frame_ids = []
        self.corner_frame_ids = []
        for sole in self.soles:
            if not pin_model.existBodyName(sole.link):
                raise ValueError(f"sole {sole.name!r}: link {sole.link!r} is not in the model")
            body_id = pin_model.getBodyId(sole.link)
            body = pin_model.frames[body_id]
            R = np.array(sole.rotation, dtype=float)
            if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
                raise ValueError(f"sole {sole.name!r}: rotation is not a proper rotation matrix")
            placement = body.placement * pin.SE3(R, np.array(sole.center, dtype=float))
            fid = pin_model.addFrame(pin.Frame(f"{sole.name}_sole", body.parentJoint, body_id,
                                               placement, pin.FrameType.OP_FRAME))
            self.sole_frame_ids.append(fid)
            ids = []
            for cname, corner in zip(CORNER_NAMES, sole.corners_in_sole()):
                cp = placement * pin.SE3(np.eye(3), corner)
                ids.append(pin_model.addFrame(pin.Frame(f"{sole.name}_{cname}", body.parentJoint, fid,
                                                        cp, pin.FrameType.OP_FRAME)))
            self.corner_frame_ids.append(tuple(ids))
        self.sole_index = {s.name: i for i, s in enumerate(self.soles)}
        # The same model without gravity: gravity is added exactly after the solve (dynamics.py).
        self.pin_model_no_gravity = pin_model.copy()
        self.pin_model_no_gravity.gravity = pin.Motion.Zero()

    # -- factories -------------------------------------------------------------------------
    @classmethod
    def from_urdf(cls, path: str | Path, *, soles: Sequence[Sole], name: str | None = None,
                  srdf: str | Path | None = None, posture: str | None = None, standing: bool = True,
                  **kw) -> "FlierModel":
        """A flier from a floating-base URDF file of any axis convention (the root link becomes
        the basic body). The rules are in `flier_model.urdf_setup`:

        - each sole's orientation is the one given (`Sole.rpy`, `.normal`, `.rotation`), else the
          down-facing face of the link's collision box (or collision STL mesh, or visual geometry),
          else the link frame; centre, length and width left out come from that face;
        - the reference posture is `q_reference` if given, else the SRDF group state `posture`
          (default "half_sitting") of `srdf`, else the neutral posture; unless given, it is made
          standing (`standing_posture`: soles level, mass centre over them; `standing=False`
          keeps it as it is);
        - every sole must face the support, upright, in the reference posture (its outward
          normal within `UPRIGHT_TOLERANCE_DEG` = 10 deg of world -z);
        - gains `k`, `b` not given hold the standing posture (`holding_gains`).

        Raises:
            ValueError: the file is missing or is not a URDF Pinocchio can read; the URDF has a
                fixed base (root link `world`); a sole does not face the support; no standing
                posture is near the reference one; an SRDF or group state is missing.
        """
        from . import urdf_setup as us

        path = Path(path)
        if not path.is_file():
            raise ValueError(f"URDF file {str(path)!r} does not exist")
        text = path.read_text()
        name = name or path.stem
        robot = us.parse_urdf(text, name)
        us.refuse_fixed_base(robot, name)
        try:
            pm = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        except Exception as exc:  # Pinocchio raises bare RuntimeError/ValueError on bad XML
            raise ValueError(f"cannot read URDF {name!r}: {exc}") from exc
        n = pm.nv - 6
        if pm.nq != pm.nv + 1:  # a joint that is not 1-DOF: the constructor says which
            cls(name=name, pin_model=pm.copy(), soles=soles)
        q_given = kw.pop("q_reference", None)
        if q_given is not None:
            joints, label = _vector(q_given, n, 0.0, "q_reference"), "given"
        elif srdf is not None:
            posture = posture or "half_sitting"
            joints, label = us.srdf_posture(pm, srdf, posture), f"SRDF {posture!r}"
        else:
            joints, label = pin.neutral(pm)[7:], "neutral"
        q = pin.neutral(pm)
        q[7:] = joints
        resolved = us.resolve_soles(pm, robot, path, soles, q)
        us.check_soles_face_support(pm, resolved, q, label)
        k, b = kw.pop("k", None), kw.pop("b", None)
        model = cls(name=name, pin_model=pm, soles=resolved, urdf_text=text, q_reference=joints, k=k, b=b, **kw)
        if q_given is None and standing:
            model.q_reference = us.standing_posture(model, joints)
        if k is None or b is None:
            k_rule, b_rule = us.holding_gains(model, model.q_reference)
            model.k = model.k if k is not None else k_rule
            model.b = model.b if b is not None else b_rule
        return model

    @classmethod
    def from_urdf_string(cls, text: str, *, soles: Sequence[Sole], name: str = "urdf", **kw) -> "FlierModel":
        try:
            pm = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        except Exception as exc:  # Pinocchio raises bare RuntimeError/ValueError on bad XML
            raise ValueError(f"cannot read URDF {name!r}: {exc}") from exc
        return cls(name=name, pin_model=pm, soles=soles, urdf_text=text, **kw)

    @classmethod
    def from_description(cls, description, *, soles: Sequence[Sole], **kw) -> "FlierModel":
        return cls(name=description.name, pin_model=description.to_pinocchio(), soles=soles,
                   urdf_text=description.to_urdf(), description=description, **kw)

    # -- named access ----------------------------------------------------------------------
    def neutral_q(self, joints: Sequence[float] | None = None) -> np.ndarray:
        """Configuration with the basic body at the world origin, upright, and the given joints."""
        q = pin.neutral(self.pin_model)
        q[7:] = self.q_reference if joints is None else _vector(joints, self.n, 0.0, "joints")
        return q

    def sole(self, name: str) -> Sole:
        try:
            return self.soles[self.sole_index[name]]
        except KeyError:
            raise ValueError(f"no sole {name!r}; the model has {list(self.sole_index)}") from None

    def height(self, joints: Sequence[float] | None = None) -> float:
        """Standing height (m): top of the highest segment solid above the lowest sole corner,
        in the posture `joints` (default: zero angles). Needs a `Description` (built-in models)."""
        if self.description is None:
            raise ValueError("height needs a model built from a Description")
        data = self.pin_model.createData()
        q = self.neutral_q(np.zeros(self.n) if joints is None else joints)
        pin.framesForwardKinematics(self.pin_model, data, q)
        top = -np.inf
        for seg in self.description.segments:
            oM = data.oMf[self.pin_model.getBodyId(seg.name)]
            for solid in seg.geometry():
                hi = solid.z_extent()[1]
                solid_top = pin.SE3(np.eye(3), np.array([solid.center[0], solid.center[1], hi]))
                top = max(top, (oM * solid_top).translation[2])
        bottom = min(data.oMf[f].translation[2] for ids in self.corner_frame_ids for f in ids)
        return float(top - bottom)


def _vector(values, n: int, default: float, what: str) -> np.ndarray:
    if values is None:
        return np.full(n, default)
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{what} must have {n} entries (one per joint), got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite, got {arr}")
    return arr

