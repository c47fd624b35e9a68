"""Drake's side of the benchmark: the flier's humanoid in a discrete MultibodyPlant with the SAP
contact solver, made as comparable as Drake allows (as mujoco_humanoid.py does for MuJoCo).

What is the same as the flier (and how):
  * the model: the URDF the flier exports (`FlierModel.urdf_text`), loaded by Drake's own URDF
    parser; its root is a free body (the flier's basic body). The URDF's collision shapes are
    removed: only the soles collide.
  * the state: the flier's (q, v) mapped joint by joint by name; the free body's pose from
    Pinocchio's position and quaternion, its spatial velocity turned from Pinocchio's body axes
    into Drake's world axes.
  * the PD law (22), tau = -k (q - q_ref) - b (dq - dq_ref): one joint actuator per joint with
    Drake's PD controller gains (p = k, d = b) and the desired state (q_ref, 0). SAP makes this
    law a constraint on the next velocity, implicit in both gains (Castro et al., "An
    unconstrained convex formulation of compliant contact", IEEE T-RO 2023).
  * contact: a box of the sole's size (length x width, its lower face on the sole plane) on each
    foot that touches, and a half space z <= 0; Drake's point contact with its default
    compliance (penetration allowance), friction 1. The flier's contact is rigid.
  * gravity 9.81 m/s^2 along -z.
"""
from __future__ import annotations

import logging
import re

import numpy as np

SOLE_THICKNESS = 0.005  # m, the sole box's half height (as MuJoCo's side)


class _NoDeformableNotice(logging.Filter):
    """Drops Drake's notice that a rigid half space takes no part in deformable contact (there is
    no deformable body here)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "not currently supported for deformable contact" not in record.getMessage()


logging.getLogger("drake").addFilter(_NoDeformableNotice())


class DrakeHumanoid:
    """A discrete (SAP) Drake plant of a FlierModel, with the state mapping from the flier's.

    Args:
        model: the FlierModel (its URDF, soles, gains).
        timestep: the plant's discrete step (s).
        colliding_soles: names of the soles whose boxes touch the ground (default: all).
        k, b, q_ref: PD gains and references per joint (default: the model's).
        floor: whether there is a ground at all (False: flight only).
    """

    def __init__(self, model, *, timestep: float = 1e-3, colliding_soles=None, k=None, b=None, q_ref=None,
                 floor: bool = True):
        from pydrake.geometry import Box, HalfSpace
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction, DiscreteContactApproximation
        from pydrake.multibody.tree import PdControllerGains
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import DiagramBuilder

        self.flier = model
        k = np.asarray(model.k if k is None else k, dtype=float)
        b = np.asarray(model.b if b is None else b, dtype=float)
        q_ref = np.asarray(model.q_reference if q_ref is None else q_ref, dtype=float)
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=timestep)
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
        urdf = re.sub(r"<collision>.*?</collision>", "", model.urdf_text, flags=re.S)
        instance = Parser(plant).AddModelsFromString(urdf, "urdf")[0]
        friction = CoulombFriction(1.0, 1.0)
        colliding = {s.name for s in model.soles} if colliding_soles is None else set(colliding_soles)
        for sole in model.soles:
            if sole.name not in colliding:
                continue
            R = np.asarray(sole.rotation, dtype=float)  # sole axes in the link frame
            centre = np.asarray(sole.center, dtype=float) + R[:, 2] * SOLE_THICKNESS  # lower face on the sole
            plant.RegisterCollisionGeometry(plant.GetBodyByName(sole.link, instance),
                                            RigidTransform(RotationMatrix(R), centre),
                                            Box(sole.length, sole.width, 2 * SOLE_THICKNESS), f"{sole.name}_sole",
                                            friction)
        if floor:
            plant.RegisterCollisionGeometry(plant.world_body(), HalfSpace.MakePose([0.0, 0.0, 1.0], [0.0, 0.0, 0.0]),
                                            HalfSpace(), "ground", friction)
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -9.81])
        names = [model.pin_model.names[j] for j in range(2, model.pin_model.njoints)]
        self.joint_names = names
        for name, kj, bj in zip(names, k, b):
            actuator = plant.AddJointActuator(f"pd_{name}", plant.GetJointByName(name, instance))
            actuator.set_controller_gains(PdControllerGains(p=float(kj), d=float(bj)))
        plant.Finalize()
        diagram = builder.Build()
        self.plant, self.diagram, self.instance = plant, diagram, instance
        self.simulator = Simulator(diagram)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        order = [names.index(plant.get_joint_actuator(i).joint().name()) for i in plant.GetJointActuatorIndices()]
        desired = np.concatenate([q_ref[order], np.zeros(len(order))])
        plant.get_desired_state_input_port(instance).FixValue(self.plant_context, desired)
        plant.get_actuation_input_port().FixValue(self.plant_context, np.zeros(plant.num_actuated_dofs()))
        (root,) = plant.GetFloatingBaseBodies()  # the URDF's root link, free after Finalize
        self.root = plant.get_body(root)
        self.joints = [plant.GetJointByName(n, instance) for n in names]
        self.soles = {s.name: s for s in model.soles if s.name in colliding}
        self.k, self.q_ref = k, q_ref
        self.dt = timestep

    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """The flier's Pinocchio state (q: x y z qx qy qz qw joints; v: body-axes twist, joint rates)."""
        from pydrake.common.eigen_geometry import Quaternion
        from pydrake.math import RigidTransform
        from pydrake.multibody.math import SpatialVelocity

        plant, ctx = self.plant, self.plant_context
        self.context.SetTime(0.0)
        quat = Quaternion(w=q[6], x=q[3], y=q[4], z=q[5])
        X = RigidTransform(quat, q[0:3])
        plant.SetFreeBodyPose(ctx, self.root, X)
        R = X.rotation().matrix()
        plant.SetFreeBodySpatialVelocity(ctx, self.root, SpatialVelocity(R @ v[3:6], R @ v[0:3]))
        for joint, qj, vj in zip(self.joints, q[7:], v[6:]):
            joint.set_angle(ctx, float(qj))
            joint.set_angular_rate(ctx, float(vj))
        self.simulator.Initialize()

    def step(self, n: int = 1) -> None:
        self.simulator.AdvanceTo(self.context.get_time() + n * self.dt)

    @property
    def time(self) -> float:
        return self.context.get_time()

    def sole_lowest_z(self, sole: str) -> float:
        """Height of the lowest corner of a sole's lower face (the sole plane) (m)."""
        s = self.soles[sole]
        X = self.plant.EvalBodyPoseInWorld(self.plant_context, self.plant.GetBodyByName(s.link, self.instance))
        R = np.asarray(s.rotation, dtype=float)
        c = np.asarray(s.center, dtype=float)
        corners = [c + R @ np.array([sx * s.length / 2, sy * s.width / 2, 0.0]) for sx in (-1, 1) for sy in (-1, 1)]
        return min(float((X @ p)[2]) for p in corners)

    def energy(self) -> float:
        """Kinetic + gravity potential + the joint springs' 0.5 k (q - q_ref)^2 (J)."""
        plant, ctx = self.plant, self.plant_context
        q = np.array([j.get_angle(ctx) for j in self.joints])
        return (plant.CalcKineticEnergy(ctx) + plant.CalcPotentialEnergy(ctx)
                + 0.5 * float(np.sum(self.k * (q - self.q_ref) ** 2)))
