"""Models: the paper's numbers, conventions, and H, h against an independent formulation."""
import numpy as np
import pinocchio as pin
import pytest

from flier_model.dynamics import mass_matrix_and_bias
from flier_model.model import FlierModel, Sole
from flier_model.models import bioloid, load_model, paper_humanoid, rigid_box, talos_reduced
from flier_model.models.paper_humanoid import GAINS_K


def test_paper_humanoid_mass_height_and_joint_numbering():
    m = paper_humanoid()
    assert m.n == 18 and m.nv == 24
    assert m.total_mass == pytest.approx(70.53, abs=1e-9)
    assert m.height() == pytest.approx(1.75, abs=1e-9)
    assert m.joint_names[0] == "waist_pitch" and m.joint_names[1] == "waist_roll"
    assert m.joint_names[4] == "right_hip_pitch" and m.joint_names[5] == "right_knee"
    assert m.joint_names[6] == "right_ankle_pitch"
    assert m.joint_names[10] == "left_hip_pitch" and m.joint_names[11] == "left_knee"
    assert list(m.k) == list(GAINS_K) and m.k[0] == 1000 and m.k[1] == 2000


def test_bioloid_has_ten_leg_joints_and_small_robot_mass():
    b = bioloid()
    assert b.n == 10
    assert 1.0 < b.total_mass < 2.5
    assert 0.3 < b.height() < 0.5


def test_talos_urdf_from_example_robot_data():
    t = talos_reduced()
    assert t.n == 32 and t.total_mass > 50
    assert [s.name for s in t.soles] == ["right_foot", "left_foot"]


def test_bad_model_inputs_raise_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        FlierModel.from_urdf(tmp_path / "missing.urdf", soles=[])
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(ValueError, match="cannot read URDF"):
        FlierModel.from_urdf(bad, soles=[Sole("f", "a", (0, 0, 0), 0.1, 0.1)])
    with pytest.raises(ValueError, match="not in the model"):
        FlierModel.from_description(paper_humanoid().description, soles=[Sole("f", "nope", (0, 0, 0), 0.1, 0.1)])
    with pytest.raises(ValueError, match="18 entries"):
        paper_humanoid(q_reference=np.zeros(3))
    with pytest.raises(ValueError, match="unknown model"):
        load_model("robbie")
    with pytest.raises(ValueError, match="must be > 0"):
        rigid_box(length=0.1, width=-1, height=0.1, mass=1)


def test_velocity_convention_is_body_twist_and_quaternion_xyzw():
    """Pinocchio's free-flyer v is the body twist (B axes); the quaternion is stored x, y, z, w."""
    m = rigid_box(length=0.2, width=0.1, height=0.4, mass=3.0)
    q = m.neutral_q()
    R = pin.rpy.rpyToMatrix(0.3, -0.2, 1.0)
    q[3:7] = pin.Quaternion(R).coeffs()
    assert np.allclose(q[3:7], [*pin.Quaternion(R).vec(), pin.Quaternion(R).w])
    v = np.zeros(6)
    v[:3] = [1.0, 0.0, 0.0]  # along the body x axis
    q2 = pin.integrate(m.pin_model, q, v * 1e-6)
    assert np.allclose((q2[:3] - q[:3]) / 1e-6, R[:, 0], atol=1e-9)


def _independent_H_and_h(model, q, v):
    """H = sum J_i^T M_i J_i with body Jacobians of each link (second paper, eq. 5), and
    h = sum J_i^T (M_i Jdot_i v + v_i x* M_i v_i) - sum J_com,i^T m_i g, written without RNEA/CRBA."""
    pm = model.pin_model
    data = pm.createData()
    pin.computeJointJacobiansTimeVariation(pm, data, q, v)
    pin.forwardKinematics(pm, data, q, v)
    pin.updateFramePlacements(pm, data)
    H = np.zeros((pm.nv, pm.nv))
    h = np.zeros(pm.nv)
    g = pm.gravity.linear
    for jid in range(1, pm.njoints):
        M = pm.inertias[jid].matrix()
        J = pin.getJointJacobian(pm, data, jid, pin.ReferenceFrame.LOCAL)
        Jdot = pin.getJointJacobianTimeVariation(pm, data, jid, pin.ReferenceFrame.LOCAL)
        H += J.T @ M @ J
        tw = J @ v
        lin, ang = tw[:3], tw[3:]
        f = M @ tw
        cross_star = np.concatenate([np.cross(ang, f[:3]), np.cross(lin, f[:3]) + np.cross(ang, f[3:])])
        h += J.T @ (M @ (Jdot @ v) + cross_star)
        inertia = pm.inertias[jid]
        R = data.oMi[jid].rotation
        J_world = R @ J[:3] - R @ pin.skew(inertia.lever) @ J[3:]  # CoM linear Jacobian, world
        h -= J_world.T @ (inertia.mass * g)
    return H, h


@pytest.mark.parametrize("make", [paper_humanoid, bioloid, talos_reduced])
def test_H_and_h_match_an_independent_formulation(make):
    model = make()
    rng = np.random.default_rng(7)
    data = model.pin_model.createData()
    for _ in range(3):
        q = pin.randomConfiguration(model.pin_model, -np.ones(model.nq), np.ones(model.nq))
        q[3:7] /= np.linalg.norm(q[3:7])
        v = rng.normal(size=model.nv)
        H, h = mass_matrix_and_bias(model, data, q, v)
        H2, h2 = _independent_H_and_h(model, q, v)
        assert np.allclose(H, H.T)
        assert np.max(np.abs(H - H2)) < 1e-9 * max(1.0, np.abs(H).max())
        assert np.max(np.abs(h - h2)) < 1e-9 * max(1.0, np.abs(h).max())
