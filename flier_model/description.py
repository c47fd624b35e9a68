"""A small tree description of an articulated body, written out as URDF.

The built-in models (the paper humanoid, the Bioloid, a rigid box) are described here as
segments (uniform boxes or cylinders with a mass, or, for a person from anthropometric tables,
a mass centre and principal inertia of their own with solids for the shape) and revolute joints. One description gives
both the Pinocchio model (`to_pinocchio`, joints numbered in the order listed, which is the
paper's q1..qn; a URDF parser would sort them by name) and the URDF text that other tools
(MuJoCo, viewers) load (`to_urdf`), so the two cannot disagree.

Frames: every link frame sits at the joint that carries the link; `com` is the segment's mass
centre in that frame (m). The root link is the basic body (torso); its frame is placed at its
mass centre so that the free-flyer position is the paper's X (torso mass centre).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class Solid:
    """A shape on a link, for its look (URDF visual and collision) and its soft contact spheres.

    Args:
        shape: "box" (size = x, y, z lengths), "cylinder" (size = radius, length; axis along z)
            or "sphere" (size = (radius,)), m.
        size: shape dimensions, m.
        center: its centre in the link frame, m.
    """

    shape: str
    size: tuple[float, ...]
    center: tuple[float, float, float]

    def z_extent(self) -> tuple[float, float]:
        """Lowest and highest z of the solid in the link frame (m)."""
        half_height = {"box": lambda s: s[2] / 2, "cylinder": lambda s: s[1] / 2, "sphere": lambda s: s[0]}
        half = half_height[self.shape](self.size)
        return self.center[2] - half, self.center[2] + half


@dataclass(frozen=True)
class Segment:
    """One rigid link: a uniform solid of the given shape and mass, or (with `inertia` and
    `solids`) a mass centre and principal inertia of its own and solids for its shape.

    Args:
        name: link name.
        mass: kg (0 for a massless connector between two joints of one anatomical joint).
        shape: "box" (size = x, y, z lengths, m) or "cylinder" (size = radius, length, m;
            axis along z) or "none" (massless connector, or a segment given by `solids`).
        size: shape dimensions, m.
        com: mass centre (and the uniform solid's centre) in the link frame, m.
        inertia: principal moments of inertia about the mass centre along the link axes x, y, z
            (kg m^2), instead of the uniform solid's (e.g. from radii of gyration).
        solids: the shapes of a segment that is not one uniform solid (look and soft contact).
    """

    name: str
    mass: float = 0.0
    shape: str = "none"
    size: tuple[float, ...] = ()
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float] | None = None
    solids: tuple[Solid, ...] = ()

    def geometry(self) -> tuple[Solid, ...]:
        """The segment's solids: `solids`, or its uniform solid (none for a connector)."""
        if self.solids:
            return self.solids
        return () if self.shape == "none" else (Solid(self.shape, tuple(self.size), tuple(self.com)),)

    def inertia_about_com(self) -> np.ndarray:
        """Rotational inertia (kg m^2) about the mass centre, link axes."""
        if self.inertia is not None:
            return np.diag(np.asarray(self.inertia, dtype=float))
        m = self.mass
        if self.shape == "box":
            a, b, c = self.size
            return np.diag([m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12])
        if self.shape == "cylinder":
            r, length = self.size
            i_t = m * (3 * r * r + length * length) / 12
            return np.diag([i_t, i_t, m * r * r / 2])
        return np.zeros((3, 3))


@dataclass(frozen=True)
class RevoluteJoint:
    """A 1-DOF revolute joint from `parent` to `child`.

    Args:
        name: joint name (readable, e.g. "right_knee").
        parent, child: link names.
        origin: joint position in the parent link frame, m (no rotation: all frames are
            parallel in the reference posture).
        axis: unit axis in the child frame.
        limit: (lower, upper) rad, informative (the dynamics does not enforce limits).
    """

    name: str
    parent: str
    child: str
    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    limit: tuple[float, float] = (-3.14, 3.14)


@dataclass(frozen=True)
class Description:
    """A tree of segments joined by revolute joints; the first segment is the basic body."""

    name: str
    segments: Sequence[Segment]
    joints: Sequence[RevoluteJoint] = field(default_factory=tuple)

    def total_mass(self) -> float:
        return float(sum(s.mass for s in self.segments))

    def to_pinocchio(self) -> pin.Model:
        """Pinocchio model with a free-flyer basic body and the joints in listed order."""
        model = pin.Model()
        model.name = self.name
        by_name = {s.name: s for s in self.segments}
        root = self.segments[0]
        joint_of_link = {root.name: model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")}
        frame_of_link = {}

        def attach(seg: Segment, joint_id: int, parent_frame: int) -> None:
            inertia = pin.Inertia(seg.mass, np.array(seg.com, dtype=float), seg.inertia_about_com())
            model.appendBodyToJoint(joint_id, inertia, pin.SE3.Identity())
            frame_of_link[seg.name] = model.addBodyFrame(seg.name, joint_id, pin.SE3.Identity(), parent_frame)

        attach(root, joint_of_link[root.name], 0)
        for j in self.joints:
            if j.parent not in joint_of_link:
                raise ValueError(f"joint {j.name!r}: parent {j.parent!r} must come earlier in the list")
            axis = np.array(j.axis, dtype=float)
            jm = pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis))
            placement = pin.SE3(np.eye(3), np.array(j.origin, dtype=float))
            jid = model.addJoint(joint_of_link[j.parent], jm, placement, j.name,
                                 np.array([100.0]), np.array([1000.0]), np.array([j.limit[0]]), np.array([j.limit[1]]))
            model.addJointFrame(jid, frame_of_link[j.parent])
            joint_of_link[j.child] = jid
            attach(by_name[j.child], jid, model.getFrameId(j.name))
        return model

    def to_urdf(self) -> str:
        """URDF text of the description (all frames parallel in the reference posture)."""
        def vec(v):
            return " ".join(f"{float(x):.12g}" for x in v)

        lines = ['<?xml version="1.0"?>', f'<robot name="{self.name}">']
        for seg in self.segments:
            lines.append(f'  <link name="{seg.name}">')
            if seg.mass > 0:
                inertia = seg.inertia_about_com()
                lines += [
                    "    <inertial>",
                    f'      <origin xyz="{vec(seg.com)}" rpy="0 0 0"/>',
                    f'      <mass value="{seg.mass:.12g}"/>',
                    f'      <inertia ixx="{inertia[0, 0]:.12g}" ixy="0" ixz="0" '
                    f'iyy="{inertia[1, 1]:.12g}" iyz="0" izz="{inertia[2, 2]:.12g}"/>',
                    "    </inertial>",
                ]
            for solid in seg.geometry():
                geom = {"box": lambda z: f'<box size="{vec(z)}"/>',
                        "cylinder": lambda z: f'<cylinder radius="{z[0]:.12g}" length="{z[1]:.12g}"/>',
                        "sphere": lambda z: f'<sphere radius="{z[0]:.12g}"/>'}[solid.shape](solid.size)
                for tag in ("visual", "collision"):
                    lines += [f"    <{tag}>", f'      <origin xyz="{vec(solid.center)}" rpy="0 0 0"/>',
                              f"      <geometry>{geom}</geometry>", f"    </{tag}>"]
            lines.append("  </link>")
        for j in self.joints:
            lines += [
                f'  <joint name="{j.name}" type="revolute">',
                f'    <parent link="{j.parent}"/>',
                f'    <child link="{j.child}"/>',
                f'    <origin xyz="{vec(j.origin)}" rpy="0 0 0"/>',
                f'    <axis xyz="{vec(j.axis)}"/>',
                f'    <limit lower="{j.limit[0]:.6g}" upper="{j.limit[1]:.6g}" effort="1000" velocity="100"/>',
                "  </joint>",
            ]
        lines.append("</robot>")
        return "\n".join(lines) + "\n"
