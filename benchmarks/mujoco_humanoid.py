"""MuJoCo's side of the benchmark: the flier's humanoid made as comparable as MuJoCo allows.

What is the same as the flier (and how):
  * the model: the URDF the flier exports (`FlierModel.urdf_text`), loaded by MuJoCo's own URDF
    importer, with a free joint on the trunk (the flier's basic body). MuJoCo refuses moving
    massless bodies, so the massless links between the axes of one anatomical joint (hip yaw and
    roll links, ...) get 1e-6 kg and 1e-9 kg m^2 (`boundmass`, `boundinertia`): 1.4e-8 of the mass.
  * the state: the flier's (q, v) mapped joint by joint by name; Pinocchio's quaternion
    (x, y, z, w) reordered to MuJoCo's (w, x, y, z); the free joint's linear velocity turned
    from Pinocchio's body axes into MuJoCo's world axes.
  * the PD law (22), tau = -k (q - q_ref) - b (dq - dq_ref): one MuJoCo position actuator per
    joint with kp = k, kv = b (no control or force limits) and ctrl = q_ref.
  * contact: a box of the sole's size (length x width, its lower face on the sole plane) on each
    foot, on a plane; every other geom collides with nothing. Only the soles of the flier's
    support touch the plane (the paper demonstration's support is under the right sole only, so
    there the left foot's box does not collide). MuJoCo's default soft contact (solref 0.02 s,
    friction 1, pyramidal cone, Newton solver); the flier's contact is rigid and, in the
    demonstration, no-slip.
  * gravity 9.81 m/s^2 (flier_model.spatial.GRAVITY), along -z.
"""
from __future__ import annotations

import numpy as np

INTEGRATORS = {"Euler": "mjINT_EULER", "implicitfast": "mjINT_IMPLICITFAST", "RK4": "mjINT_RK4",
               "implicit": "mjINT_IMPLICIT"}


class MujocoHumanoid:
    """A compiled MuJoCo model of a FlierModel, with the state mapping to and from the flier's.

    Args:
        model: the FlierModel (its URDF, soles, gains).
        timestep: MuJoCo's time step (s).
        integrator: a key of INTEGRATORS.
        colliding_soles: names of the soles whose boxes touch the plane (default: all).
        k, b: PD gains per joint (default: the model's); b = 0 and k > 0 is a conservative spring.
        spring: make the PD law a passive joint spring (stiffness k about q_ref, damping b) instead
            of actuators, so that MuJoCo's own energy (`data.energy`) contains its potential.
        floor: whether there is a plane at all (False: flight only).
    """

    def __init__(self, model, *, timestep: float = 1e-3, integrator: str = "implicitfast", colliding_soles=None,
                 k=None, b=None, q_ref=None, spring: bool = False, floor: bool = True, energy: bool = False):
        import mujoco

        self.mj = mujoco
        self.flier = model
        k = np.asarray(model.k if k is None else k, dtype=float)
        b = np.asarray(model.b if b is None else b, dtype=float)
        q_ref = np.asarray(model.q_reference if q_ref is None else q_ref, dtype=float)
        spec = mujoco.MjSpec.from_string(model.urdf_text)
        spec.compiler.boundmass = 1e-6
        spec.compiler.boundinertia = 1e-9
        spec.option.timestep = timestep
        spec.option.gravity = [0.0, 0.0, -9.81]
        spec.option.integrator = getattr(mujoco.mjtIntegrator, INTEGRATORS[integrator])
        if energy:
            spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
        for geom in spec.geoms:  # the URDF's visual/collision shapes: no contact, no mass
            geom.contype = 0
            geom.conaffinity = 0
            geom.group = 3
        root = spec.worldbody.first_body()
        root.add_freejoint()
        colliding = {s.name for s in model.soles} if colliding_soles is None else set(colliding_soles)
        for sole in model.soles:
            if sole.name not in colliding:
                continue
            body = spec.body(sole.link)
            R = np.asarray(sole.rotation, dtype=float)  # sole axes in the link frame
            thickness = 0.005
            centre = np.asarray(sole.center, dtype=float) + R[:, 2] * thickness  # lower face on the sole
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, R.flatten())
            body.add_geom(name=f"{sole.name}_sole", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[sole.length / 2, sole.width / 2, thickness], pos=centre, quat=quat,
                          contype=1, conaffinity=0, mass=0.0, group=0)
        if floor:
            spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1],
                                    contype=0, conaffinity=1)
        names = [model.pin_model.names[j] for j in range(2, model.pin_model.njoints)]
        self.joint_names = names
        for name, kj, bj, qr in zip(names, k, b, q_ref):
            joint = spec.joint(name)
            if spring:
                joint.stiffness = [float(kj), 0.0, 0.0]  # MuJoCo 4: polynomial coefficients
                joint.springref = float(qr)
                joint.damping = [float(bj), 0.0, 0.0]
            else:
                act = spec.add_actuator(name=f"pd_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
                act.set_to_position(kp=float(kj), kv=float(bj))
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
                act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in names])
        self.vadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in names])
        if not spring:
            self.data.ctrl[:] = q_ref[[names.index(m.actuator(i).name[3:]) for i in range(m.nu)]]
        self.sole_geoms = {s.name: m.geom(f"{s.name}_sole").id for s in model.soles if s.name in colliding}
        self.floor = m.geom("floor").id if floor else None

    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """The flier's Pinocchio state (q: x y z qx qy qz qw joints; v: body-axes twist, joint rates)."""
        mj, d = self.mj, self.data
        ctrl = d.ctrl.copy()
        mj.mj_resetData(self.model, d)
        d.qpos[0:3] = q[0:3]
        d.qpos[3:7] = [q[6], q[3], q[4], q[5]]
        d.qpos[self.qadr] = q[7:]
        R = np.zeros(9)
        mj.mju_quat2Mat(R, d.qpos[3:7])
        d.qvel[0:3] = R.reshape(3, 3) @ v[0:3]  # MuJoCo: world-axes linear velocity of the body origin
        d.qvel[3:6] = v[3:6]                    # body-axes angular velocity, as Pinocchio's
        d.qvel[self.vadr] = v[6:]
        d.ctrl[:] = ctrl
        mj.mj_forward(self.model, d)

    def sole_lowest_z(self, sole: str) -> float:
        """Height of the lowest corner of a sole box's lower face (m)."""
        g = self.sole_geoms[sole]
        d = self.data
        R = d.geom_xmat[g].reshape(3, 3)
        hx, hy, hz = self.model.geom_size[g]
        corners = [d.geom_xpos[g] + R @ np.array([sx * hx, sy * hy, -hz]) for sx in (-1, 1) for sy in (-1, 1)]
        return min(c[2] for c in corners)

    def contacts_of(self, sole: str) -> int:
        g = self.sole_geoms[sole]
        d = self.data
        return sum(1 for i in range(d.ncon) if g in (d.contact[i].geom1, d.contact[i].geom2))

    def step(self, n: int = 1) -> None:
        self.mj.mj_step(self.model, self.data, nstep=n)
