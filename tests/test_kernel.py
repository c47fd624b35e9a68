"""The compiled evaluation kernel (flier_model/kernel) against the Python reference
(dynamics.evaluate) at random states of every built-in model and every contact mode, and the
paper demonstration's event log run by each.

Tolerance [choice]: 1e-12 relative to the scale of each quantity (its largest magnitude in the
reference, e.g. max |a_i| for a; for the reactions F, force, torque and normal force the largest
multiplier of the contact set; for the margins the largest margin; for positions and gaps 1 m
plus the largest coordinate, so a gap of 0 is held to 1e-12 m). Relative to a scale and not per
entry because the two implementations do the same operations in a different order (Eigen
against numpy/BLAS/LAPACK, LLT against dpotrf, partial-pivot LU against dgesv, Jacobi SVD
against dgelsd): each result differs by round-off of the largest terms that went into it, and
an entry small by cancellation (a margin near zero, a joint at rest) carries that round-off.
Where the problem itself is ill-conditioned (the Bioloid's light servo links make cond(H) large,
and its double support nearly singular), no two correct implementations agree to 1e-12: there
the tolerance is 64 times the round-off floor of that state, never below 1e-12: the larger
difference between the reference and itself (a) with its Cholesky solves replaced by LU solves
and its least squares by numpy's symmetric eigensolver (the same mathematics in another order) and (b) at
q, v, tau changed in their last bit (the problem's own sensitivity to round-off). The Bioloid in
double support is held to 1e-11 at least: its reaction system is ill-conditioned (sigma_min /
sigma_max down to 3.6e-5 in these states; where both soles are flat it is singular, its legs having
no hip yaw, and dynamics.solve_reactions gives the minimum-norm solution:
test_bioloid_redundant_double_support), and the two solves (lstsq, Eigen's LDLT or symmetric
eigensolver) leave round-off of up to 1.5e-12 of the reaction scale in these states.
Every state of the humanoid, Talos and the box is held to 1e-12 itself.
"""
from __future__ import annotations

import zlib
from contextlib import contextmanager

import numpy as np
import pinocchio as pin
import pytest

from flier_model.contact import SoleContact, new_contact
from flier_model.dynamics import evaluate, kinematics
from flier_model.kernel import KernelUnavailable, NativeKernel
from flier_model.models import bioloid, paper_humanoid, rigid_box, talos_reduced
from flier_model.objects import ObjectKinematics, SupportRegion, rpy_to_matrix
from flier_model.soft_contact import SoftContact

TOL = 1e-12
OMEGA, ZETA = 20.0, 1.0

FACTORIES = {
    "paper_humanoid": paper_humanoid,
    "bioloid": bioloid,
    "talos_reduced": talos_reduced,
    "rigid_box": lambda: rigid_box(length=0.3, width=0.2, height=0.1, mass=5.0),
}

# Contact modes: per sole a corner set (None: free); the second entry is the compliant soles.
SINGLE = {"none": [None], "full": [frozenset(range(4))]}
SINGLE.update({f"edge{k}": [frozenset([k, (k + 1) % 4])] for k in range(4)})
SINGLE.update({f"corner{k}": [frozenset([k])] for k in range(4)})
SINGLE.update({"full3": [frozenset([0, 1, 2])]})  # three corners: FULL
DOUBLE = {
    "full+full": [frozenset(range(4)), frozenset(range(4))],
    "full+edge": [frozenset(range(4)), frozenset([3, 0])],
    "edge+corner": [frozenset([1, 2]), frozenset([2])],
    "corner+corner": [frozenset([0]), frozenset([3])],
    "edge+edge": [frozenset([0, 1]), frozenset([2, 3])],
}


@pytest.fixture(scope="module")
def models():
    out = {}
    for name, factory in FACTORIES.items():
        model = factory()
        out[name] = (model, SoftContact.of_model(model))
    return out


@pytest.fixture(scope="module")
def kernels(models):
    try:
        return {name: NativeKernel(model, soft) for name, (model, soft) in models.items()}
    except KernelUnavailable as exc:
        pytest.fail(f"the kernel must build on a machine that runs the suite: {exc}")


def random_state(model, soft, rng, *, moving: bool, depth: float = 0.003):
    """A random (q, v, tau, obj): joints about the reference posture, a random orientation, the
    object's plane tilted and placed so the lowest soft sphere sinks `depth` into it."""
    q = model.neutral_q()
    q[:3] = rng.normal(size=3) * 0.1
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] += rng.normal(size=model.n) * 0.3
    v = rng.normal(size=model.nv) * 0.5
    tau = rng.normal(size=model.n) * 5.0
    R = rpy_to_matrix(*(rng.normal(size=3) * 0.2))
    n = R[:, 2]
    data = model.pin_model.createData()
    pin.forwardKinematics(model.pin_model, data, q)
    heights = (soft.sphere_centers(data) @ n - soft.radius)[soft.sole_of < 0]  # not a sole's own spheres
    p = n * (heights.min() + depth) + R @ np.array([*rng.normal(size=2) * 0.1, 0.0])
    z = np.zeros(3)
    if moving:
        obj = ObjectKinematics(p, R, rng.normal(size=3), rng.normal(size=3),
                               rng.normal(size=3) * 3, rng.normal(size=3) * 3)
    else:
        obj = ObjectKinematics(p, R, z, z, z, z)
    return q, v, tau, obj


def make_contacts(model, q, v, obj, corner_sets, rng):
    """Contacts anchored near the current pose (anchors moved a little, so that the Baumgarte
    terms s are nonzero)."""
    data = model.pin_model.createData()
    feet = kinematics(model, data, q, v)
    out = []
    for i in range(len(model.soles)):
        corners = corner_sets[i] if i < len(corner_sets) else None
        if corners is None:
            out.append(None)
            continue
        c = new_contact(feet[i], corners, obj)
        out.append(SoleContact(c.corners, c.anchor_p + rng.normal(size=3) * 1e-3,
                               c.anchor_R @ pin.exp3(rng.normal(size=3) * 1e-2)))
    return out


def _err(x, y, scale):
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    assert x.shape == y.shape
    return float(np.max(np.abs(x - y))) / scale if x.size else 0.0


def compare(model, soft, kernel, q, v, tau, obj, contacts, compliant=frozenset(), support=SupportRegion.plane(),
            modes=()):
    """The largest scaled difference of each quantity, and the tolerance of each (`modes`: the
    reference's contact modes, the kernel's own)."""
    data = model.pin_model.createData()
    ref = evaluate(model, data, 0.0, q, v, obj, tau, contacts, omega=OMEGA, zeta=ZETA, soft=soft,
                   compliant_soles=compliant, support=support, modes=modes)
    got = kernel.evaluate(0.0, q, v, obj, tau, contacts, omega=OMEGA, zeta=ZETA, compliant=compliant,
                          support=support)
    assert got is not None
    with _lu_solves():
        alt = evaluate(model, data, 0.0, q, v, obj, tau, contacts, omega=OMEGA, zeta=ZETA, soft=soft,
                       compliant_soles=compliant, support=support, modes=modes)
    rng = np.random.default_rng(0)

    def nudged_by_eps(x):
        """x with each element moved by a random fraction of one machine epsilon."""
        return x * (1 + np.finfo(float).eps * rng.uniform(-1, 1, size=np.shape(x)))

    from flier_model.simulator import configuration_rate

    dy = np.concatenate([configuration_rate(q, v), ref.a])
    assert np.max(np.abs(got.dy - dy)) <= TOL * np.max(np.abs(dy)) + 64 * np.max(np.abs(got.a - ref.a))
    floor = _errors(alt, ref, obj)
    for _ in range(4):
        nudged = evaluate(model, data, 0.0, nudged_by_eps(q), nudged_by_eps(v), obj, nudged_by_eps(tau), contacts,
                          omega=OMEGA, zeta=ZETA, soft=soft, compliant_soles=compliant, support=support, modes=modes)
        floor = {k: max(x, y) for (k, x), y in zip(floor.items(), _errors(nudged, ref, obj).values())}
    errs = _errors(got, ref, obj)
    tol = {k: max(TOL, 64 * floor[k]) for k in errs}
    return errs, tol, ref, got


@contextmanager
def _lu_solves():
    """dynamics.evaluate with LU solves in place of its Cholesky ones and a pseudo-inverse in
    place of its least squares: the same mathematics in another order (the round-off floor)."""
    import flier_model.dynamics as dyn

    saved = dyn.cho_factor, dyn.cho_solve, dyn.solve_reactions
    dyn.cho_factor, dyn.cho_solve = (lambda H: H), (lambda H, b: np.linalg.solve(H, b))
    # the reactions' least squares (more than 6 rows) by the symmetric eigensolver (or, where a contact
    # slips and A is not symmetric, LAPACK's other SVD), the same rank rule
    dyn.solve_reactions = lambda A, b: saved[2](A, b) if len(b) <= 6 else _weighted_other_solve(A, b)
    try:
        yield
    finally:
        dyn.cho_factor, dyn.cho_solve, dyn.solve_reactions = saved


def _weighted_other_solve(A, b):
    """dynamics.solve_reactions's minimum-norm solution (rank_weight on each singular direction)
    from numpy's symmetric eigensolver instead of lstsq and the SVD (A = J H^-1 J^T), or, for the
    non-symmetric A = J H^-1 G^T of a slipping contact, from scipy's gesvd (numpy's is gesdd)."""
    import scipy.linalg

    from flier_model.dynamics import rank_weight

    if np.max(np.abs(A - A.T)) > 1e-9 * np.max(np.abs(A)):
        U, sv, Vt = scipy.linalg.svd(A, lapack_driver="gesvd")
        w = rank_weight(sv / sv[0])
        return Vt.T @ np.divide(w * (U.T @ b), sv, out=np.zeros_like(sv), where=w > 0)
    lam, V = np.linalg.eigh((A + A.T) / 2)
    w = rank_weight(np.abs(lam) / np.max(np.abs(lam)))
    return V @ np.divide(w * (V.T @ b), lam, out=np.zeros_like(lam), where=w > 0)


def _errors(got, ref, obj):
    pos = 1.0 + max(float(np.max(np.abs(f.p_corners))) for f in ref.feet) + float(np.max(np.abs(obj.p)))
    errs = {"a": _err(got.a, ref.a, np.max(np.abs(ref.a))), "H": _err(got.H, ref.H, np.max(np.abs(ref.H)))}
    F_scale = max([np.max(np.abs(r.F)) for r in ref.reactions if r is not None], default=1.0)
    m_scale = max([np.max(np.abs(r.margins)) for r in ref.reactions if r is not None and r.margins.size], default=1.0)
    for i, (rr, rk) in enumerate(zip(ref.reactions, got.reactions)):
        assert (rr is None) == (rk is None)
        errs[f"gaps{i}"] = _err(got.gaps[i], ref.gaps[i], pos)
        errs[f"corners{i}"] = _err(got.feet[i].p_corners, ref.feet[i].p_corners, pos)
        errs[f"J_corners{i}"] = _err(got.feet[i].J_corners, ref.feet[i].J_corners, pos)
        if rr is None:
            continue
        assert rk.character == rr.character
        errs[f"F{i}"] = _err(rk.F, rr.F, F_scale)
        errs[f"normal{i}"] = abs(rk.normal - rr.normal) / F_scale
        errs[f"force{i}"] = _err(rk.force, rr.force, F_scale)
        errs[f"torque{i}"] = _err(rk.torque, rr.torque, F_scale)
        errs[f"margins{i}"] = _err(rk.margins, rr.margins, m_scale)
        for name in ("J", "A", "s", "s_dot", "p_point", "rot_axes"):
            x, y = getattr(ref.rows[i], name), getattr(got.rows[i], name)
            errs[f"rows{i}.{name}"] = _err(y, x, max(1.0, float(np.max(np.abs(x))) if x.size else 1.0))
        if ref.rows[i].expand is not None:  # slipping (test_kernel_slip.py): E, G = E^T J, the full rows
            for name, x, y in (("expand", ref.rows[i].expand, got.rows[i].expand), ("G", ref.rows[i].G, got.rows[i].G),
                               ("full.J", ref.rows[i].full.J, got.rows[i].full.J),
                               ("full.s_dot", ref.rows[i].full.s_dot, got.rows[i].full.s_dot)):
                errs[f"rows{i}.{name}"] = _err(y, x, max(1.0, float(np.max(np.abs(x)))))
    sr, sk = ref.soft, got.soft
    gen_scale = max(1.0, float(np.max(np.abs(sr.generalized_force))))
    errs["soft.gen"] = _err(sk.generalized_force, sr.generalized_force, gen_scale)
    errs["soft.force"] = _err(sk.force, sr.force, gen_scale)
    errs["soft.torque"] = _err(sk.torque, sr.torque, gen_scale)
    errs["soft.forces"] = _err(sk.forces, sr.forces, gen_scale)
    errs["soft.points"] = _err(sk.points, sr.points, pos)
    errs["soft.penetration"] = abs(sk.penetration - sr.penetration) / pos
    assert sk.touching == sr.touching
    return errs


def _check(errs, tol, what):
    bad = {k: (v, tol[k]) for k, v in errs.items() if not v <= tol[k]}
    assert not bad, f"{what}: kernel differs from the reference beyond the tolerance (error, tolerance): {bad}"


@pytest.mark.parametrize("moving", [False, True], ids=["still", "moving"])
@pytest.mark.parametrize("mode", sorted(SINGLE))
@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_single_sole_modes(models, kernels, name, mode, moving):
    model, soft = models[name]
    rng = np.random.default_rng(zlib.crc32(f"{name} {mode} {moving}".encode()))
    for _ in range(3):
        q, v, tau, obj = random_state(model, soft, rng, moving=moving)
        contacts = make_contacts(model, q, v, obj, SINGLE[mode], rng)
        errs, tol, ref, _ = compare(model, soft, kernels[name], q, v, tau, obj, contacts)
        assert ref.soft.points.shape[0] > 0  # the soft spheres take part
        _check(errs, tol, f"{name} {mode}")


@pytest.mark.parametrize("mode", sorted(DOUBLE))
@pytest.mark.parametrize("name", ["paper_humanoid", "bioloid", "talos_reduced"])
def test_double_support(models, kernels, name, mode):
    model, soft = models[name]
    rng = np.random.default_rng(zlib.crc32(f"{name} {mode}".encode()))
    for _ in range(3):
        q, v, tau, obj = random_state(model, soft, rng, moving=True)
        contacts = make_contacts(model, q, v, obj, DOUBLE[mode], rng)
        errs, tol, _, _ = compare(model, soft, kernels[name], q, v, tau, obj, contacts)
        if name == "bioloid":  # singular reaction system: see the module's docstring
            tol = {k: max(x, 1e-11) for k, x in tol.items()}
        _check(errs, tol, f"{name} {mode}")


@pytest.mark.parametrize("twist", [0.0, 3e-4, 1e-3], ids=["singular", "band-low", "band-high"])
def test_bioloid_redundant_double_support(models, kernels, twist):
    """The Bioloid on both flat soles of a tilted, moving deck (place_on_object): the reaction
    system is singular (legs without hip yaw), its smallest singular value round-off, or with the
    right hip roll turned by `twist` (rad) 3.4e-10 or 3.8e-9 of the largest (it grows as twist^2),
    inside the band where dynamics.rank_weight gives that direction part of its share. The kernel
    against the reference, as every state above."""
    from flier_model.dynamics import RANK_CUT, RANK_KEEP, mass_matrix_and_bias
    from flier_model.objects import ContactObject, PrescribedMotion
    from flier_model.simulator import place_on_object

    model, soft = models["bioloid"]
    rng = np.random.default_rng(5)
    obj = ObjectKinematics(np.array([0.1, 0.2, 0.05]), rpy_to_matrix(0.1, -0.05, 0.3), rng.normal(size=3),
                           rng.normal(size=3), rng.normal(size=3) * 3, rng.normal(size=3) * 3)
    q, _ = place_on_object(model, ContactObject(PrescribedMotion(lambda t: obj)), x=0.1, y=-0.05, height=0.0)
    q[7] += twist
    v = rng.normal(size=model.nv) * 0.1
    tau = rng.normal(size=model.n) * 0.5
    contacts = make_contacts(model, q, v, obj, DOUBLE["full+full"], rng)
    errs, tol, ref, _ = compare(model, soft, kernels["bioloid"], q, v, tau, obj, contacts)
    data = model.pin_model.createData()
    H, _ = mass_matrix_and_bias(model, data, q, v)
    J = np.vstack([r.J for r in ref.rows])
    sv = np.linalg.svd(J @ np.linalg.solve(H, J.T), compute_uv=False)
    ratio = sv[-1] / sv[0]
    assert (ratio < RANK_CUT) if twist == 0.0 else (RANK_CUT < ratio < RANK_KEEP), ratio
    tol = {k: max(x, 1e-11) for k, x in tol.items()}  # as test_double_support's Bioloid
    _check(errs, tol, f"bioloid twist {twist}")


@pytest.mark.parametrize("name", ["paper_humanoid", "bioloid", "talos_reduced"])
def test_compliant_soles(models, kernels, name):
    """A compliant sole's corner spheres act (placed to sink into the surface), beside a rigid
    contact of the other sole; and both soles compliant."""
    model, soft = models[name]
    rng = np.random.default_rng(7)
    for compliant, sets in ((frozenset([0]), [None, frozenset(range(4))]), (frozenset([0, 1]), [None, None])):
        for _ in range(3):
            q, v, tau, obj = random_state(model, soft, rng, moving=True)
            data = model.pin_model.createData()
            feet = kinematics(model, data, q, v)
            n = obj.R[:, 2]
            lowest = min(float(np.min(feet[i].p_corners @ n)) for i in compliant)
            obj = ObjectKinematics(obj.p + n * ((lowest - obj.p @ n) + 0.004), obj.R, obj.v, obj.w, obj.a, obj.alpha)
            contacts = make_contacts(model, q, v, obj, sets, rng)
            errs, tol, ref, _ = compare(model, soft, kernels[name], q, v, tau, obj, contacts, compliant)
            sole_spheres = {s.link for s in soft.spheres if s.sole in compliant}
            assert sole_spheres & set(ref.soft.touching)  # a sole's corner sphere acts
            _check(errs, tol, f"{name} compliant {sorted(compliant)}")


@pytest.mark.parametrize("name", ["paper_humanoid", "bioloid"])
def test_rigid_soles_corner_spheres_outside_the_support_region(models, kernels, name):
    """A support region (a half plane through the soles, and a rectangle) with both soles sunk
    4 mm: sole 0 in rigid contact (its held corners' spheres stand aside), the spheres of its
    free corners and of sole 1 act where their corners lie outside the region."""
    model, soft = models[name]
    rng = np.random.default_rng(11)
    acting = 0
    for sets in ([frozenset(range(4)), None], [frozenset([0, 1]), None], [None, None]):
        for _ in range(3):
            q, v, tau, obj = random_state(model, soft, rng, moving=True)
            data = model.pin_model.createData()
            feet = kinematics(model, data, q, v)
            n = obj.R[:, 2]
            lowest = min(float(np.min(f.p_corners @ n)) for f in feet)
            obj = ObjectKinematics(obj.p + n * ((lowest - obj.p @ n) + 0.004), obj.R, obj.v, obj.w, obj.a, obj.alpha)
            corners_O = np.array([obj.to_object(p) for f in feet for p in f.p_corners])
            mid = np.median(corners_O[:, 0])
            for support in (SupportRegion(half_plane=(1.0, 0.0, float(mid))),
                            SupportRegion(x_min=float(mid), y_max=float(np.median(corners_O[:, 1])))):
                contacts = make_contacts(model, q, v, obj, sets, rng)
                errs, tol, ref, _ = compare(model, soft, kernels[name], q, v, tau, obj, contacts, support=support)
                _check(errs, tol, f"{name} {support}")
                acting += int(np.sum(soft.sole_of[ref.soft.spheres] >= 0))
    assert acting > 0  # corner spheres of rigid soles did act (the comparison covers them)


def test_no_soft_contact_and_free_flight(models):
    """Without a soft contact (the paper's flier) the kernel gives the same, soft left None."""
    model, soft = models["paper_humanoid"]
    kernel = NativeKernel(model, None)
    rng = np.random.default_rng(3)
    data = model.pin_model.createData()
    for sets in ([None, None], [frozenset(range(4)), None], [frozenset([0, 1]), frozenset([2])]):
        q, v, tau, obj = random_state(model, soft, rng, moving=True)
        contacts = make_contacts(model, q, v, obj, sets, rng)
        ref = evaluate(model, data, 0.0, q, v, obj, tau, contacts, omega=OMEGA, zeta=ZETA)
        got = kernel.evaluate(0.0, q, v, obj, tau, contacts, omega=OMEGA, zeta=ZETA)
        assert got.soft is None and ref.soft is None
        assert _err(got.a, ref.a, np.max(np.abs(ref.a))) <= TOL


def test_evaluation_is_the_kernels_and_unknown_fields_are_refused(models, kernels):
    """A contact marked slipping, with no friction mode to have it slip (a kernel without modes,
    the reference without them), keeps its no-slip rows in both; the kernel's evaluation says it
    is the kernel's, gives the reference's of the same instant on request (once), and refuses a
    field it does not have, by name, instead of guessing it from the reference. (Slipping under
    friction: tests/test_kernel_slip.py.)"""
    model, soft = models["paper_humanoid"]
    rng = np.random.default_rng(5)
    q, v, tau, obj = random_state(model, soft, rng, moving=False)
    contacts = make_contacts(model, q, v, obj, [frozenset(range(4)), None], rng)
    slipping = [SoleContact(contacts[0].corners, contacts[0].anchor_p, contacts[0].anchor_R, slip=(1.0, 0.0, 0.0)),
                None]
    errs, tol, ref, got = compare(model, soft, kernels["paper_humanoid"], q, v, tau, obj, slipping)
    assert got.rows[0].expand is None and ref.rows[0].expand is None and len(got.rows[0].A) == 6
    _check(errs, tol, "slip marked, no friction mode")
    calls = []

    def python():
        calls.append(1)
        return evaluate(model, model.pin_model.createData(), 0.0, q, v, obj, tau, contacts, omega=OMEGA, zeta=ZETA,
                        soft=soft)

    got = kernels["paper_humanoid"].evaluate(0.0, q, v, obj, tau, contacts, omega=OMEGA, zeta=ZETA, python=python)
    _ = (got.a, got.reactions, got.gaps, got.soft, got.feet, got.rows, got.H)
    assert not calls  # everything above is the kernel's
    assert got.source == "kernel" and got.reference().source == "reference"
    assert got.reference() is got.reference() and calls == [1]
    with pytest.raises(AttributeError, match="no attribute 'velocity_of_the_moon'"):
        got.velocity_of_the_moon


def test_model_check_refuses_a_different_model(models):
    """The kernel's C++ model is checked against the Python one (nq, nv, joints in order,
    frames), and one that differs is refused with what differs."""
    from flier_model.kernel import check_same_model

    pm = models["bioloid"][0].pin_model_no_gravity
    same = (pm.nq, pm.nv, pm.njoints, pm.nframes, list(pm.names))
    check_same_model("bioloid", same, pm)
    names = list(pm.names)
    names[2], names[3] = names[3], names[2]
    for wrong in ((pm.nq + 1, *same[1:]), (*same[:3], pm.nframes - 1, same[4]), (*same[:4], names)):
        with pytest.raises(KernelUnavailable, match="differs from the Python one"):
            check_same_model("bioloid", wrong, pm)


def _demo_logs():
    from flier_model.scenarios import scenario
    from flier_model.simulator import Settings

    logs = {}
    for mode in ("python", "auto"):
        sc = scenario("paper-drop")
        make, settings = sc.simulator, Settings(kernel=mode)
        sc.simulator = lambda settings=settings, make=make: make(settings)
        result = sc.run(dt=1e-3, progress=False)
        logs[mode] = [(e.t, e.kind, e.sole, e.before, e.after) for e in result.events]
    return logs["python"], logs["auto"]


@pytest.fixture(scope="module")
def demo_logs():
    return _demo_logs()


# The demo's corner at 1.1256 s: after the impact of the pivoting sole's other corner and the
# lift-off at the same instant, the corner just released sits at gap = -hysteresis +- 1e-15 m
# (round-off); its touch function starts at +-1e-15 and, when it starts below zero, never falls
# through zero: the corner then sinks through the support unseen (in the reference's own run
# this happens at 1.1292 s: a right-sole corner 1.6 cm below the support by 1.146 s, 5 cm by
# 1.29 s, with no contact). Which branch a run takes is decided by the sign of that round-off,
# so no implementation that is not bit-identical to the reference can promise its log beyond
# that instant. `Simulator._touch_offset`, applied after bounces only, would cover it: applied
# after lift-offs too it makes the two logs agree to 6e-13 s with 18 events each, but changes
# the reference's documented log.
KNIFE_EDGE = 1.1256


@pytest.mark.slow
def test_paper_demo_event_log_kernel_against_reference(demo_logs):
    """The paper demonstration with the kernel gives the reference's event log (kinds, soles,
    characters, and times to 1e-9 s) up to and including the lift-off at 1.1256 s."""
    ref, got = demo_logs

    def up_to_knife_edge(log):
        """Touch-down, to-edge, to-corner, the corner impact and its lift-off."""
        return log[:5]

    assert up_to_knife_edge(ref)[-1][1] == "lift-off" and abs(up_to_knife_edge(ref)[-1][0] - KNIFE_EDGE) < 1e-4
    assert [e[1:] for e in up_to_knife_edge(got)] == [e[1:] for e in up_to_knife_edge(ref)]
    assert max(abs(a[0] - b[0]) for a, b in zip(up_to_knife_edge(got), up_to_knife_edge(ref))) < 1e-9


@pytest.mark.slow
def test_paper_demo_whole_event_log_kernel_against_reference(demo_logs):
    """The whole log, to the documented stop: measured equal, times within 5e-13 s. Beyond
    1.1256 s this holds because the kernel's round-off at the released corners happens to have
    the reference's signs (KNIFE_EDGE): a failure here after a change of round-off is that knife
    edge, not a physics difference; the test above holds the part the dynamics decide."""
    ref, got = demo_logs
    assert [e[1:] for e in got] == [e[1:] for e in ref]
    assert max(abs(a[0] - b[0]) for a, b in zip(got, ref)) < 1e-9


def test_without_a_compiler_the_reference_runs_with_one_warning(monkeypatch):
    """No compiler and no built library: the simulator runs on the Python reference, warning once."""
    import warnings

    import flier_model.kernel as fk
    import flier_model.kernel.build as kb
    from flier_model.scenarios import scenario

    monkeypatch.delenv("FLIER_KERNEL", raising=False)
    monkeypatch.setattr(fk, "_LIB", None)
    monkeypatch.setattr(fk, "_LIB_ERROR", None)
    monkeypatch.setattr(fk, "_WARNED", set())
    monkeypatch.setattr(kb, "find_library", lambda: None)
    monkeypatch.setattr(kb, "_compiler", lambda: None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(2):
            sim = scenario("paper-drop").simulator()
            sim.advance(0.15)
    msgs = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(msgs) == 1 and "no C++ compiler" in msgs[0], msgs
    assert sim.evaluator.kernel is None and sim.current().source == "reference"
    assert [e.kind for e in sim.events] == ["impact"]


# -- the integrator's inner loop in C++ (kernel/stepper.py) ----------------------------------------
def _standing_on_a_moving_deck(jerks=((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))):
    """The paper humanoid in full-sole contact on a deck moving by a second-order hold (heave,
    roll and surge with accelerations; with `jerks`, linear and angular, a third-order one), its
    joints off their references: a step whose error control is decided by the dynamics, not by
    round-off (a free fall's error is round-off)."""
    from flier_model.objects import ContactObject, SecondOrderHold
    from flier_model.simulator import Settings, Simulator, place_on_object

    model = paper_humanoid()
    hold = SecondOrderHold(0.0, (0.3, -0.2, 0.1), (0.05, -0.03, 0.2), (0.4, 0.1, -0.2), (0.1, 0.05, -0.02),
                           (0.8, -0.5, 1.2), (0.3, -0.4, 0.2), *jerks)
    obj = ContactObject(hold)
    q, v = place_on_object(model, obj, joints=model.q_reference + 0.02, t=0.0)
    return lambda stepper: Simulator(model, obj, q, v, settings=Settings(stepper=stepper))


THIRD_ORDER = ((2.0, -1.5, 0.7), (-0.9, 0.6, 1.1))  # m/s^3, rad/s^3: the deck's jerks


@pytest.mark.parametrize("jerks", [((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), THIRD_ORDER],
                         ids=["second-order-hold", "third-order-hold"])
def test_kernel_stepper_takes_scipys_dop853_step(jerks):
    """One DOP853 step from the same state by the kernel (KernelDOP853) and by scipy with the
    Python right-hand side: the same step, the next step size to 1e-6 relative (the error
    estimate is a difference of stage sums about 1/rtol = 1e10 times smaller than the stages, so
    its round-off is eps / rtol ~ 1e-6 of it; h goes as its -1/8th power: measured 7e-8), the same
    state and dense output to 1e-12 of the state's scale (round-off of the stages, which the
    kernel sums in another order)."""
    from scipy.integrate import DOP853

    from flier_model.kernel.stepper import KernelDOP853

    sim = _standing_on_a_moving_deck(jerks)("auto")
    s = sim.settings
    y0 = np.concatenate([sim.q, sim.v])
    ev = sim.evaluator
    native = KernelDOP853(ev.rate, 0.0, y0, np.inf, native=ev.native_step, rtol=s.rtol, atol=s.atol,
                          max_step=s.max_step)
    assert native._stepper is not None, "the kernel stepper does not apply to a held contact on a hold"
    ref = DOP853(ev.rate, 0.0, y0, np.inf, rtol=s.rtol, atol=s.atol, max_step=s.max_step)
    assert native.h_abs == ref.h_abs  # the first step: scipy's own selection in both
    for _ in range(3):
        native.step()
        ref.step()
        scale = np.max(np.abs(ref.y)) + 1.0
        assert native._extra_ready  # the kernel took it
        assert native.t == ref.t and native.h_abs == pytest.approx(ref.h_abs, rel=1e-6)
        assert np.max(np.abs(native.y - ref.y)) < 1e-12 * scale
        tm = 0.5 * (native.t_old + native.t)
        assert np.max(np.abs(native.dense_output()(tm) - ref.dense_output()(tm))) < 1e-12 * scale
        native.t, native.y, native.f, native.h_abs = ref.t, ref.y.copy(), ref.f.copy(), ref.h_abs  # step on together


def test_kernel_stepper_runs_the_simulation_as_scipy_does():
    """0.3 s on the moving deck, the kernel's steps against scipy's: the same events, and the
    same final state to 1e-9 of its scale (the two step sequences differ by round-off)."""
    runs = {}
    for stepper in ("python", "auto"):
        sim = _standing_on_a_moving_deck()(stepper)
        sim.advance(0.3)
        runs[stepper] = sim
    a, b = runs["python"], runs["auto"]
    assert [(e.kind, e.sole) for e in a.events] == [(e.kind, e.sole) for e in b.events]
    assert all(abs(x.t - y.t) < 1e-9 for x, y in zip(a.events, b.events))
    scale = np.max(np.abs(np.concatenate([a.q, a.v]))) + 1.0
    assert np.max(np.abs(np.concatenate([a.q - b.q, a.v - b.v]))) < 1e-9 * scale
    assert b._run.integrator.solver._stepper is not None and a._run.integrator.solver._stepper is None


def test_a_restart_for_new_inputs_starts_with_the_step_reached(monkeypatch):
    """Every communication step of a moving platform restarts the integration (new hold).
    Starting it with the step the interrupted integration reached on its own (not scipy's
    first-step heuristic, which ignores stiffness and overshoots) takes fewer evaluations for
    the same trajectory. Oracle: the same run with the hint taken out (counted, not timed)."""
    import flier_model.event_integrator as event_integrator
    from flier_model.cosim import CoSimFlier
    from flier_model.models.paper_humanoid import STAND_POSTURE
    from flier_model.platforms import PlatformMotion

    def run(hint: bool):
        solvers = []

        class Recording(event_integrator.DOP853Events):
            def __init__(self, *args, first_step=None, **options):
                super().__init__(*args, first_step=first_step if hint else None, **options)
                solvers.append(self.solver)

        monkeypatch.setitem(event_integrator.INTEGRATORS, "dop853", Recording)
        deck, flier = PlatformMotion(), CoSimFlier(paper_humanoid(q_reference=STAND_POSTURE))
        for name, value in {"z.amplitude": 0.05, "z.period": 2.0, "roll.amplitude": 0.02, "roll.period": 3.0}.items():
            deck.set(name, value)
        for i, q in enumerate(STAND_POSTURE, start=1):
            flier.set(f"initial.q[{i}]", float(q))
            flier.set(f"q_ref[{i}]", float(q))
        for i in range(1, 15):  # the ship case's stiffened legs and waist
            flier.set(f"k[{i}]", 3000.0)
            flier.set(f"b[{i}]", 60.0)
        assert not deck.initialize(0.0)
        flier.values.update(deck.signals(0.0))
        assert not flier.initialize(0.0)
        for k in range(30):  # 0.3 s at 10 ms
            t = 0.01 * k
            deck.step(t, 0.01)
            assert not flier.step(t, 0.01)
            flier.values.update(deck.signals(t + 0.01))
        return sum(s.nfev for s in solvers), np.concatenate([flier.sim.q, flier.sim.v])

    (n_hint, y_hint), (n_plain, y_plain) = run(True), run(False)
    assert n_hint < 0.95 * n_plain, (n_hint, n_plain)   # measured 8,539 against 9,228 (13 % fewer on the ship deck)
    assert np.max(np.abs(y_hint - y_plain)) < 1e-8      # the same trajectory, to the integrator's tolerance
