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

from dataclasses import dataclass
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


@dataclass(frozen=True)
class Sole:
    """A rectangular foot sole on a link.

    Args:
        name: contact name used in outputs, e.g. "right_foot".
        link: name of the link (URDF link / Pinocchio body frame) that carries the sole.
        center: sole centre in the link frame, m.
        length: extent along the sole x axis (forward), m.
        width: extent along the sole y axis (left), m.
        rotation: rotation of the sole frame in the link frame (3x3); identity when the link
            axes already are x forward, y left, z up.
    """

    name: str
    link: str
    center: tuple[float, float, float]
    length: float
    width: float
    rotation: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def corners_in_sole(self) -> np.ndarray:
        """The 4 corners (4x3) in the sole frame, numbered as CORNER_NAMES."""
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
    def from_urdf(cls, path: str | Path, *, soles: Sequence[Sole], name: str | None = None, **kw) -> "FlierModel":
        """A flier from a floating-base URDF file (the root link becomes the basic body).

        Raises:
            ValueError: the file is missing or is not a URDF Pinocchio can read.
        """
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"URDF file {str(path)!r} does not exist")
        text = path.read_text()
        return cls.from_urdf_string(text, soles=soles, name=name or path.stem, **kw)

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
            if seg.shape == "none":
                continue
            oM = data.oMf[self.pin_model.getBodyId(seg.name)]
            lo, hi = seg.z_extent()
            top = max(top, (oM * pin.SE3(np.eye(3), np.array([seg.com[0], seg.com[1], hi]))).translation[2])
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

