"""URDF humanoids of any convention (issue 7, item 5): sole orientation given or found from the
link's box, soles that do not face the support and fixed bases refused, a standing default
posture with gains that hold it, for the library, `flier build --urdf` and the FMU via fmpy.

Every check has its own oracle: sole normals from Pinocchio forward kinematics of a model built
here straight from the URDF, the posture from the SRDF text, the box from the URDF text, the
mass centre against the hull of the sole corners, the root joint from the URDF text."""
import math
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from fmpy.validation import validate_fmu
from scipy.spatial import Delaunay
from test_fmu import Slave

from flier_model.contact import Character
from flier_model.model import FlierModel, Sole
from flier_model.models import example_robot_data_file, talos_reduced
from flier_model.objects import ContactObject
from flier_model.simulator import Simulator, place_on_object
from flier_model.spatial import GRAVITY
from flier_model.urdf_setup import KAPPA, UPRIGHT_TOLERANCE_DEG, ZETA

TALOS = example_robot_data_file("talos_data/robots/talos_reduced.urdf")
TALOS_BOX = example_robot_data_file("talos_data/robots/talos_reduced_box.urdf")
TALOS_SRDF = example_robot_data_file("talos_data/srdf/talos.srdf")
HUMAN = example_robot_data_file("human_description/robots/human.urdf")
UR5 = example_robot_data_file("ur_description/urdf/ur5_robot.urdf")
TALOS_SOLES = ["--sole", "right_foot:right_sole_link:0.21:0.138", "--sole", "left_foot:left_sole_link:0.21:0.138"]


def flier(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "co_sim.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def srdf_state(path, name):
    """Joint name -> angle of an SRDF group state, read from the XML text."""
    root = ET.parse(path).getroot()
    state = next(g for g in root.iter("group_state") if g.get("name") == name)
    return {j.get("name"): float(j.get("value")) for j in state.iter("joint") if j.get("name") != "root_joint"}


def world_frames(model, q):
    data = model.pin_model.createData()
    pin.framesForwardKinematics(model.pin_model, data, q)
    return data


def com_over_support(model, q, margin=0.02):
    """The mass centre's ground projection lies inside the hull of the sole corners, `margin` m
    inside every side (the hull shrunk about its centroid)."""
    data = world_frames(model, q)
    corners = np.array([data.oMf[f].translation[:2] for ids in model.corner_frame_ids for f in ids])
    c = pin.centerOfMass(model.pin_model, model.pin_model.createData(), q)[:2]
    centre = corners.mean(axis=0)
    shrunk = centre + (corners - centre) * (1 - margin / np.min(np.ptp(corners, axis=0) / 2))
    return Delaunay(shrunk).find_simplex(c) >= 0


def start_value(slave, name) -> float:
    """The default of a variable as the FMU's model description declares it."""
    return float(slave.vars[name].start)


@pytest.fixture(scope="module")
def talos_fmu(tmp_path_factory):
    """Talos built once by the CLI, with its SRDF half-sitting posture."""
    dest = tmp_path_factory.mktemp("talos_fmu")
    proc = flier("build", "--urdf", TALOS, *TALOS_SOLES, "--srdf", TALOS_SRDF, "--dest", dest)
    assert proc.returncode == 0, proc.stderr
    return dest / "TalosReduced.fmu"


# -- Talos: standing posture and gains ---------------------------------------------------------
def test_talos_library_stands_two_seconds_in_half_sitting():
    model = talos_reduced()
    half = srdf_state(TALOS_SRDF, "half_sitting")
    expected = np.array([half.get(name, 0.0) for name in model.joint_names])  # grippers: not in it
    assert np.max(np.abs(model.q_reference - expected)) < 0.01  # made level: a few mrad
    assert model.q_reference[model.joint_names.index("leg_right_4_joint")] == pytest.approx(0.86, abs=0.01)
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj)
    data = world_frames(model, q)
    for f in model.sole_frame_ids:  # both soles flat, level, on the ground
        assert abs(data.oMf[f].translation[2]) < 1e-9
        assert np.degrees(np.arccos(np.clip(data.oMf[f].rotation[2, 2], -1.0, 1.0))) < 1e-5
    assert com_over_support(model, q)
    sim = Simulator(model, obj, q, v)
    assert [c.character for c in sim.contacts] == [Character.FULL, Character.FULL]
    pm = model.pin_model
    com0 = pin.centerOfMass(pm, pm.createData(), q).copy()
    drift, characters = [], []

    def sample(ev):
        drift.append(np.linalg.norm(pin.centerOfMass(pm, pm.createData(), ev.q) - com0))
        characters.append([c.character if c is not None else None for c in sim.contacts])

    sim.advance(2.0, sample_times=list(np.arange(1, 201) * 0.01), on_sample=sample)
    assert sim.t == pytest.approx(2.0) and sim.stopped is None
    assert len(sim.impacts) <= 2
    assert all(c == [Character.FULL, Character.FULL] for c in characters) and len(characters) == 200
    assert max(drift) < 0.005  # m; measured 2.9 mm (KAPPA = 30)


def test_holding_gains_follow_the_documented_rule(tmp_path):
    """k = KAPPA m g l and b = 2 ZETA sqrt(k I) on a body with one arm joint, from the URDF numbers."""
    arm_mass, lever, i_own = 2.0, 0.3, 0.01
    urdf = f"""<robot name="one_arm">
  <link name="body"><inertial><origin xyz="0 0 0"/><mass value="20"/>
    <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 -0.4"/><geometry><box size="0.4 0.3 0.2"/></geometry></collision></link>
  <link name="arm"><inertial><origin xyz="{lever} 0 0"/><mass value="{arm_mass}"/>
    <inertia ixx="{i_own}" iyy="{i_own}" izz="{i_own}" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="body"/><child link="arm"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="100" velocity="5"/></joint>
</robot>"""
    path = tmp_path / "one_arm.urdf"
    path.write_text(urdf)
    model = FlierModel.from_urdf(path, soles=[Sole("bottom", "body")], standing=False)
    sole = model.soles[0]  # the box's bottom face, its longer side forward
    assert sole.center == pytest.approx((0, 0, -0.5)) and (sole.length, sole.width) == pytest.approx((0.4, 0.3))
    k = KAPPA * arm_mass * GRAVITY * lever
    assert model.k[0] == pytest.approx(k, rel=1e-9)
    assert model.b[0] == pytest.approx(2 * ZETA * math.sqrt(k * (i_own + arm_mass * lever ** 2)), rel=1e-9)


def test_talos_fmu_from_the_cli_stands_two_seconds_through_fmpy(talos_fmu):
    assert validate_fmu(str(talos_fmu)) == []
    s = Slave(talos_fmu, "urdf").init()
    half = srdf_state(TALOS_SRDF, "half_sitting")
    names = talos_reduced().joint_names
    for j, name in enumerate(names, start=1):  # the default posture is the SRDF's, made level
        assert start_value(s, f"q_ref[{j}]") == pytest.approx(half.get(name, 0.0), abs=0.01)
        assert start_value(s, f"initial.q[{j}]") == start_value(s, f"q_ref[{j}]")
    knee = names.index("leg_right_4_joint") + 1
    assert start_value(s, f"k[{knee}]") > 1000  # the holding gains, not the old 100 N m/rad
    com0 = np.array([s.get(f"com.{a}") for a in "xyz"])
    assert 0.8 < com0[2] < 0.95
    drift = 0.0
    for _ in range(20):
        s.step(0.1)
        assert s.get("right_foot.contact") == 1 and s.get("left_foot.contact") == 1
        drift = max(drift, float(np.linalg.norm([s.get(f"com.{a}") for a in "xyz"] - com0)))
    assert s.t == pytest.approx(2.0)
    assert s.get("impacts") <= 2
    assert drift < 0.005
    s.close()


# -- sole orientation: given, found from the box, checked ----------------------------------------
def test_sole_found_from_the_collision_box_of_talos_box_urdf():
    box = ET.parse(TALOS_BOX).getroot().find("link[@name='leg_right_6_link']/collision")
    size = [float(x) for x in box.find("geometry/box").get("size").split()]
    z = float(box.find("origin").get("xyz").split()[2])
    model = FlierModel.from_urdf(TALOS_BOX, soles=[Sole("right_foot", "leg_right_6_link"),
                                                   Sole("left_foot", "leg_left_6_link")],
                                 srdf=TALOS_SRDF)
    sole = model.sole("right_foot")
    assert sole.center == pytest.approx((0.0, 0.0, z - size[2] / 2))
    assert (sole.length, sole.width) == pytest.approx((size[0], size[1]))
    assert np.allclose(sole.rotation, np.eye(3)) and "collision box" in sole.how
    # the sole frame is the URDF's own sole link moved down to the box face
    data = world_frames(model, model.neutral_q())
    sole_link = data.oMf[model.pin_model.getBodyId("right_sole_link")]
    ours = data.oMf[model.sole_frame_ids[0]]
    assert np.allclose(ours.rotation, sole_link.rotation, atol=1e-12)
    assert np.allclose(sole_link.actInv(ours.translation), [0, 0, z - size[2] / 2 + 0.107], atol=1e-12)


def _plain_model(path):
    pm = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    return pm, pm.createData()


@pytest.mark.slow
@pytest.mark.parametrize("soles", [
    [Sole("right_foot", "right_foot"), Sole("left_foot", "left_foot")],  # found from the foot mesh
    [Sole("right_foot", "right_foot", (0.07, -0.075, 0.0), 0.25, 0.1, normal="-y"),
     Sole("left_foot", "left_foot", (0.07, -0.075, 0.0), 0.25, 0.1, normal="-y")],
    [Sole("right_foot", "right_foot", (0.07, -0.075, 0.0), 0.25, 0.1, rpy=(-math.pi / 2, 0, 0)),
     Sole("left_foot", "left_foot", (0.07, -0.075, 0.0), 0.25, 0.1, rpy=(-math.pi / 2, 0, 0))],
], ids=["inferred", "normal", "rpy"])
def test_human_y_up_starts_upright_and_stands(soles, request):
    model = FlierModel.from_urdf(HUMAN, soles=soles)
    # oracle: the y-up foot's sole faces -y_link, so S = (x_L, -z_L, y_L)
    for s in model.soles:
        assert np.allclose(s.rotation, pin.rpy.rpyToMatrix(-math.pi / 2, 0, 0), atol=1e-12)
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj)
    # forward kinematics of a model built here straight from the URDF, at the same q
    pm, data = _plain_model(HUMAN)
    pin.framesForwardKinematics(pm, data, q)
    z = {name: data.oMf[pm.getBodyId(name)].translation[2] for name in
         ("right_foot", "left_foot", "middle_pelvis", "middle_thorax", "middle_head")}
    assert z["middle_head"] > z["middle_thorax"] > z["middle_pelvis"] > max(z["right_foot"], z["left_foot"]) + 0.7
    for name in ("right_foot", "left_foot"):  # the foot's -y axis points down
        down = data.oMf[pm.getBodyId(name)].rotation @ np.array([0.0, -1.0, 0.0])
        angle = np.degrees(np.arccos(np.clip(-down[2], -1.0, 1.0)))
        assert angle < UPRIGHT_TOLERANCE_DEG and angle < 1e-5  # flat, in the standing posture
    com = pin.centerOfMass(pm, data, q)
    assert 0.85 < com[2] < 1.15  # measured 1.00 m (74.7 kg, head at 1.5 m)
    assert com_over_support(model, q)
    sim = Simulator(model, obj, q, v)
    assert [c.character for c in sim.contacts] == [Character.FULL, Character.FULL]
    if request.node.callspec.id != "inferred":
        return  # the same body; one short run is enough
    lowest = []
    corner_ids = [f for ids in model.corner_frame_ids for f in ids]
    sim.advance(0.2, sample_times=[0.05, 0.1, 0.15, 0.2],
                on_sample=lambda ev: lowest.append(min(world_frames(model, ev.q).oMf[f].translation[2]
                                                       for f in corner_ids)))
    assert min(lowest) > -1e-6  # not below the deck
    assert pin.centerOfMass(pm, data, sim.q)[2] > com[2] - 0.01
    assert len(sim.impacts) <= 2 and [c.character for c in sim.contacts] == [Character.FULL, Character.FULL]


def test_link_frame_sole_of_a_y_up_model_is_refused(tmp_path):
    """Without geometry to find it from, the y-up foot's link frame is used as the sole frame,
    and refused: its normal points forward, not down. The message names the fix."""
    robot = ET.parse(HUMAN).getroot()
    for link in robot.iter("link"):
        for el in link.findall("visual") + link.findall("collision"):
            link.remove(el)
    bare = tmp_path / "human_bare.urdf"
    ET.ElementTree(robot).write(bare)
    proc = flier("build", "--urdf", bare, "--sole", "right_foot:right_foot:0.25:0.1", "--sole",
                 "left_foot:left_foot:0.25:0.1", "--dest", tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "'right_foot'" in proc.stderr and "does not face the support" in proc.stderr
    assert "normal=-y" in proc.stderr and "tolerance 10 deg" in proc.stderr
    assert not list(tmp_path.glob("*.fmu"))
    # the same sole given its orientation builds
    proc = flier("build", "--urdf", bare, "--sole", "right_foot:right_foot:0.25:0.1:0.07,-0.075,0:normal=-y",
                 "--sole", "left_foot:left_foot:0.25:0.1:0.07,-0.075,0:rpy=-1.5707963267948966,0,0", "--dest", tmp_path)
    assert proc.returncode == 0, proc.stderr
    path = tmp_path / "HumanBare.fmu"
    s = Slave(path, "urdf").init()
    assert 0.85 < s.get("com.z") < 1.15 and s.get("right_foot.contact") == 1 and s.get("left_foot.contact") == 1
    s.step(0.05)
    assert s.get("right_foot.contact") == 1 and s.get("left_foot.contact") == 1 and s.get("com.z") > 0.85
    s.close()
    # and in Python: a clear ValueError
    with pytest.raises(ValueError, match=r"sole 'right_foot' .* does not face the support"):
        FlierModel.from_urdf(HUMAN, soles=[Sole("right_foot", "right_foot", (0, 0, 0), 0.25, 0.1, normal="-z")])


def test_a_sole_turned_by_its_rpy_is_refused_on_talos():
    with pytest.raises(ValueError, match=r"'right_foot' on link 'right_sole_link' .* 90\.\d deg from straight down"):
        FlierModel.from_urdf(TALOS, soles=[Sole("right_foot", "right_sole_link", (0, 0, 0), 0.21, 0.138,
                                                rpy=(0.0, math.pi / 2, 0.0))])


# -- fixed base -------------------------------------------------------------------------------
def test_fixed_base_ur5_is_refused(tmp_path):
    robot = ET.parse(UR5).getroot()
    children = {j.find("child").get("link") for j in robot.findall("joint")}
    root = next(link.get("name") for link in robot.findall("link") if link.get("name") not in children)
    assert root == "world"
    fix = next(j for j in robot.findall("joint") if j.find("parent").get("link") == root)
    assert fix.get("type") == "fixed"
    proc = flier("build", "--urdf", UR5, "--sole", "tool:wrist_3_link:0.1:0.1", "--dest", tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "fixed base" in proc.stderr and "floating base" in proc.stderr and "'world'" in proc.stderr
    assert not list(tmp_path.glob("*.fmu"))
    with pytest.raises(ValueError, match="root link must be the free body"):
        FlierModel.from_urdf(UR5, soles=[Sole("tool", "wrist_3_link", (0, 0, 0), 0.1, 0.1)])


@pytest.mark.slow
def test_bad_sole_specs_are_refused_with_the_syntax(tmp_path):
    for spec, words in (("right_foot", "NAME:LINK"), ("r:right_sole_link:0.2:wide", "width needs 1 number"),
                        ("r:right_sole_link:0.2:0.1:rpy=1,2", "rpy needs 3 numbers"),
                        ("r:right_sole_link:0.2:0.1:normal=up", "sole normal 'up'"),
                        ("r:right_sole_link", "give them")):
        proc = flier("build", "--urdf", TALOS, "--sole", spec, "--dest", tmp_path)
        assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr, (spec, proc.stderr)
