"""What makes the flier stiff, as the W of a Rosenbrock-W step, and which integrator a segment takes.

The joint PD law tau = -K (q_j - q_ref) - B (v_j - dq_ref) is stiff through the joints' small
effective inertias (standing on the deck the pelvis between the waist and hip-pitch dampers
moves at about -2,700 1/s; a foot on its ankle damper in flight at about -13,400 1/s). Its
exact Jacobian in the contact-constrained dynamics a = P (tau + ...) is

    W = [[0, G(q)], [-P S^T K S G+(q), -P S^T B S]]

with G(q) the configuration rate dq/dt = G(q) v, G+ its left inverse (G+ G = I), S the
selection of the joint coordinates, and P = M^-1 - M^-1 G_c^T (J_c M^-1 G_c^T)^-1 J_c M^-1 the
inverse inertia projected on the active contact rows (J_c; G_c their force rows, = J_c unless a
contact slips). Everything W needs (M, the rows) is in the evaluation at the step's start, so
it costs no further evaluation. The velocity-product and gravity terms, the contact
stabilisation (omega 20 rad/s) and the object's motion are left out: they are not stiff.
The touching soft-contact spheres add their Hunt-Crossley stiffness and damping along their
normals and their regularised friction's damping along the tangents (`sphere_gains`), in
generalised coordinates through their contact points' Jacobians (one Pinocchio pass, only
while a sphere touches).

`choose` picks the integrator of a segment: DOP853 where its step is bounded by accuracy, not
by stability, else ROS34PW2, by the evaluations per simulated second each would need.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgetrf, dgetrs  # LAPACK directly: scipy.linalg's checks cost more than the solve

__all__ = ["AUTO_SPAN", "ContactPDW", "DOP853_REAL_STABILITY_BOUND", "Stiffness", "choose"]

# h |lambda| <= 6.39 on the negative real axis for DOP853's stability function (scipy's tableau;
# benchmarks/bench.py computes it: dop853_real_stability_bound).
DOP853_REAL_STABILITY_BOUND = 6.39
EVALUATIONS_PER_STEP = {"dop853": 12, "rosenbrock": 4}  # accepted steps: stages + the end's evaluation


def configuration_rate_matrix(q: np.ndarray, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """G(q) (dq/dt = G v: base position rate R v_lin, quaternion rate 0.5 quat * (w, 0), joint
    rates) and its left inverse G+ (for a unit quaternion: R^T, 4 G_quat^T, I)."""
    x, y, z, w = q[3:7]
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    G_quat = 0.5 * np.array([[w, -z, y], [z, w, -x], [-y, x, w], [-x, -y, -z]])
    nq = nv + 1
    G = np.zeros((nq, nv))
    G[:3, :3] = R
    G[3:7, 3:6] = G_quat
    G_plus = np.zeros((nv, nq))
    G_plus[:3, :3] = R.T
    G_plus[3:6, 3:7] = 4.0 * G_quat.T
    joints = np.arange(6, nv)
    G[joints + 1, joints] = 1.0
    G_plus[joints, joints + 1] = 1.0
    return G, G_plus


def projected_inverse_inertia(ev) -> np.ndarray:
    """P = M^-1 - M^-1 G_c^T (J_c M^-1 G_c^T)^-1 J_c M^-1 on the evaluation's active contact rows."""
    M_inv = np.linalg.inv(np.asarray(ev.H))
    rows = [r for r in ev.rows if r is not None]
    if not rows:
        return M_inv
    J = np.vstack([r.J for r in rows]) if len(rows) > 1 else rows[0].J
    G = np.vstack([r.G for r in rows]) if len(rows) > 1 else rows[0].G
    X = M_inv @ G.T
    try:
        return M_inv - X @ np.linalg.solve(J @ X, J @ M_inv)
    except np.linalg.LinAlgError:  # redundant rows: the least-squares projection
        return M_inv - X @ np.linalg.lstsq(J @ X, J @ M_inv, rcond=None)[0]


class ContactPDW:
    """W of the PD law and the touching soft spheres, projected on the contacts, at one
    evaluation (see the module's docstring).

    (c I - W) u = r is solved by eliminating the position block: with u = (x, z), r = (r1, r2),
    x = (r1 + G z) / c and (c I + P (B_v + K_v / c)) z = r2 - P K_v G+ r1 / c, an nv x nv system
    (G+ G = I). K_v, B_v: the joints' K, B on the joint coordinates, plus sum J_n^T k_n J_n and
    sum J^T d J of the touching spheres (`sphere_gains`)."""

    def __init__(self, ev, k: np.ndarray, b: np.ndarray, soft=None, data=None):
        nv = self.nv = len(ev.v)
        self.P = projected_inverse_inertia(ev)
        self.G, self.G_plus = configuration_rate_matrix(ev.q, nv)
        self.k, self.b = np.asarray(k, dtype=float), np.asarray(b, dtype=float)
        self.P_joints = self.P[:, 6:]
        self.K_v = self.B_v = None  # the spheres' part: None while none touches
        result = getattr(ev, "soft", None) if soft is not None else None
        if result is not None and len(result.spheres):
            K_s, B_s = sphere_gains(soft, data, ev, result)
            self.K_v, self.B_v = K_s, B_s
            self.K_v[6:, 6:] += np.diag(self.k)
            self.B_v[6:, 6:] += np.diag(self.b)
            self.PK_v, self.PB_v = self.P @ self.K_v, self.P @ self.B_v

    def solver(self, c: float):
        nv = self.nv
        if self.K_v is None:
            E = np.zeros((nv, nv))
            E[:, 6:] = self.P_joints * (self.b + self.k / c)
            PK = self.P_joints * (self.k / c)
        else:
            E = self.PB_v + self.PK_v / c
            PK = (self.PK_v / c) @ self.G_plus
        E.flat[::nv + 1] += c
        lu, piv, info = dgetrf(E)
        if info != 0:
            raise np.linalg.LinAlgError(f"c I - W is singular (c = {c:g})")
        G = self.G
        joints_only = self.K_v is None
        out = np.empty(2 * nv + 1)

        def solve(r: np.ndarray) -> np.ndarray:
            r1 = r[:nv + 1]
            z = dgetrs(lu, piv, r[nv + 1:] - PK @ (r1[7:] if joints_only else r1))[0]
            x = out.copy()
            x[:nv + 1] = (r1 + G @ z) / c
            x[nv + 1:] = z
            return x
        return solve

    def matrix(self) -> np.ndarray:
        """W itself (for tests and the spectral estimate's check)."""
        nv = self.nv
        W = np.zeros((2 * nv + 1, 2 * nv + 1))
        W[:nv + 1, nv + 1:] = self.G
        if self.K_v is None:
            W[nv + 1:, :nv + 1] = -(self.P_joints * self.k) @ self.G_plus[6:]
            W[nv + 1:, nv + 7:] = -self.P_joints * self.b
        else:
            W[nv + 1:, :nv + 1] = -self.PK_v @ self.G_plus
            W[nv + 1:, nv + 1:] = -self.PB_v
        return W

    def fastest_rate(self) -> float:
        """An estimate of the largest |lambda| of W: the modes of lambda^2 + lambda P_jj B + P_jj K
        = 0 (P_jj the joint block of P), from the largest eigenvalues of P_jj B and P_jj K: the
        overdamped root rho_B / 2 + sqrt(rho_B^2 / 4 - ...) bounded by rho_B / 2 + sqrt(rho_B^2 / 4
        + rho_K) (exact for one mode)."""
        if self.K_v is None:
            P_jj = self.P[6:, 6:]
            rho_b = float(np.max(np.abs(np.linalg.eigvals(P_jj * self.b))))
            rho_k = float(np.max(np.abs(np.linalg.eigvals(P_jj * self.k))))
        else:
            rho_b = float(np.max(np.abs(np.linalg.eigvals(self.PB_v))))
            rho_k = float(np.max(np.abs(np.linalg.eigvals(self.PK_v))))
        return 0.5 * rho_b + np.sqrt(0.25 * rho_b ** 2 + rho_k)


def sphere_gains(soft, data, ev, result) -> tuple[np.ndarray, np.ndarray]:
    """K_v, B_v (nv x nv) of the touching soft spheres at the evaluation: for each, the normal
    stiffness p f_n / delta and damping alpha k delta^p of the Hunt-Crossley law along J_n = n^T J_C,
    and the regularised friction's damping mu f_n / sqrt(|u_t|^2 + v_s^2) along the two tangents
    (J_C the Jacobian of the sphere's lowest point, n the support's normal; the support plane
    only, as the kernel's soft pass)."""
    import pinocchio as pin

    model = soft.model
    pm = model.pin_model
    nv = model.nv
    law = soft.law
    joint_of = np.concatenate([[g[0]] * len(g[2]) for g in soft._groups])
    pin.computeJointJacobians(pm, data, ev.q)
    obj = ev.obj
    n = obj.R[:, 2]
    K_s, B_s = np.zeros((nv, nv)), np.zeros((nv, nv))
    LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    tangents = np.linalg.svd(n[None, :])[2][1:]  # two unit vectors orthogonal to n
    for index, C, f in zip(result.spheres, result.points, result.forces):
        j = int(joint_of[index])
        J = pin.getJointJacobian(pm, data, j, LWA)
        r = C - data.oMi[j].translation
        J_C = J[:3] - np.cross(r, J[3:].T).T  # v_C = v_j + w x r
        delta = max(float(-(C - obj.p) @ n), 1e-12)
        fn = float(f @ n)
        J_n = n @ J_C
        K_s += np.outer(J_n, J_n) * (law.exponent * fn / delta)
        B_s += np.outer(J_n, J_n) * (law.dissipation * law.stiffness * delta ** law.exponent)
        u = J_C @ ev.v - (obj.v + np.cross(obj.w, C - obj.p))
        u_t = u - (u @ n) * n
        d_t = law.friction * fn / np.sqrt(u_t @ u_t + law.slip_speed ** 2)
        for t in tangents:
            J_t = t @ J_C
            B_s += np.outer(J_t, J_t) * d_t
    return K_s, B_s


class Stiffness:
    """What makes one simulation stiff, for its integrators: `w(t, y)` (the ContactPDW at the
    evaluation the integrator has just made there: the evaluator's cache holds it, no further
    evaluation) and the memory of the "auto" rule (`choose`), which the simulator saves."""

    def __init__(self, evaluator):
        self.evaluator = evaluator
        self.data = evaluator.model.pin_model.createData()  # the spheres' Jacobians: not the evaluator's Data
        self.memory: dict = {}

    def w(self, t: float, y: np.ndarray) -> ContactPDW:
        ev = self.evaluator
        return ContactPDW(ev.at_state(t, y), ev.k, ev.b, ev.soft, self.data)


AUTO_SPAN = 0.05  # s: with held inputs, "auto" decides again after this much of one integrator
# s: ROS34PW2's free step measured longer ago than this no longer speaks for it (the motion and the
# inputs' hold change what it can take): "auto" tries it again where DOP853 is at its stability bound
AUTO_RETRY = 1.0
# [choice, measured] What a ROS34PW2 evaluation costs in compiled DOP853 stepper evaluations, the
# rule's weight: its steps in the kernel too (kernel.cpp's ros34pw2_step: W's projection, one LU
# per step size, five solves a step) 1.6 (26.6 us against 16.7 us per evaluation inside the steps,
# B2's body on the deck at tolerance 1e-6, 2026-12-25); its Python steps (while a soft sphere
# touches: W needs the spheres' gains) 5 (1.45 ms against 0.31 ms per evaluation, the same body,
# their Python side, W and the solves, loaded machine).
ROSENBROCK_EVALUATION_COST = {"kernel": 1.6, "python": 5.0}


def choose(stiffness: Stiffness, solver, first_step: float | None) -> tuple[str, float]:
    """"dop853" or "rosenbrock" for the integration from where `solver` (just made, or just
    run to the end of its span) is, and the estimate of the fastest rate |lambda| (1/s) it went by.

    DOP853's steps are bounded by h_s = 6.39 / |lambda| (|lambda| the fastest rate of W,
    `ContactPDW.fastest_rate`); ROS34PW2 costs 4 evaluations a step against DOP853's 12, each
    ROSENBROCK_EVALUATION_COST of the compiled DOP853's where DOP853's steps are compiled, so it
    pays where its own (accuracy-bounded) step h_R exceeds h_s / 3 (h_s * 1.6 / 3 with both
    compiled, h_s * 5 / 3 with ROS34PW2's steps Python's while spheres touch). The rule goes by steps
    measured on the run: `first_step`, the free step the integration before reached, is
    DOP853's or ROS34PW2's according to the kind that ran, kept in the simulator's
    `Stiffness.memory` (part of its state) with ROS34PW2's last free step:
    - after ROS34PW2: ROS34PW2 while it is the cheaper by h_R;
    - after DOP853: ROS34PW2 when DOP853 ran at its stability bound (its step >= 0.8 h_s),
      unless ROS34PW2's last free step, measured within AUTO_RETRY, says it costs more;
    - with nothing measured (the first integration), and after an event (no free step carried
      over): DOP853 first, the kind that ran after an event.
    With held inputs an integration runs AUTO_SPAN at most before the rule is asked again
    (integrators/events.py, AutoEvents), so a long segment takes the cheaper method too."""
    t0, y0 = solver.t, solver.y
    w = stiffness.w(t0, y0)
    rate = w.fastest_rate()
    h_s = DOP853_REAL_STABILITY_BOUND / rate if rate > 0 else np.inf
    memory = dict(stiffness.memory)
    last, h_r = memory.get("kind"), memory.get("rosenbrock_step")
    if h_r is not None and t0 - memory.get("rosenbrock_at", t0) > AUTO_RETRY:
        h_r = None
    compiled = getattr(solver, "_stepper", None) is not None  # DOP853's steps in C++ (KernelDOP853)
    # where DOP853's steps are compiled so are ROS34PW2's, but for W with touching spheres
    cost = ROSENBROCK_EVALUATION_COST["python" if w.K_v is not None else "kernel"] if compiled else 1.0
    per = {"dop853": EVALUATIONS_PER_STEP["dop853"], "rosenbrock": EVALUATIONS_PER_STEP["rosenbrock"] * cost}
    if last == "rosenbrock" and first_step is not None:
        h_r = memory["rosenbrock_step"] = first_step
        memory["rosenbrock_at"] = t0
    if first_step is None:
        kind = last or "dop853"
    elif last == "rosenbrock":
        kind = "rosenbrock" if per["rosenbrock"] / first_step < per["dop853"] / h_s else "dop853"
    else:
        bound = first_step >= 0.8 * h_s
        kind = "rosenbrock" if bound and (h_r is None or per["rosenbrock"] / h_r < per["dop853"] / h_s) else "dop853"
    memory["kind"] = kind
    stiffness.memory = memory
    return kind, rate
