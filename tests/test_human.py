"""A person from height, mass and sex (issue 11, item 1): de Leva's (1996) segments on the paper
humanoid's joints, through the library (`human_model`), the CLI (`flier build --human`) and
Human.fmu via fmpy.

Oracles: de Leva's Table 4 numbers typed here again with the arithmetic written out (not read
from flier_model/models/human.py), the masses' sum, the published range of the standing mass
centre's height, ZMP = CoP and the weight carried by the reactions at rest, and Flier.fmu's
interface (the core with the paper humanoid) for the variable names."""
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from test_fmu import Slave

from flier_model.cosim import CoSimFlier
from flier_model.models import paper_humanoid
from flier_model.models.human import human_model
from flier_model.models.paper_humanoid import JOINT_LABELS, STAND_POSTURE
from flier_model.soft_contact import SoftContact
from flier_model.spatial import GRAVITY

PEOPLE = [(1.80, 80.0, "male"), (1.80, 80.0, "female"), (1.55, 48.0, "female"), (2.05, 120.0, "male"),
          (1.0, 20.0, "male"), (2.3, 250.0, "female")]


def flier(*args):
    return subprocess.run([sys.executable, "-m", "co_sim.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=600, check=False)


def link_inertia(model, joint_name: str) -> pin.Inertia:
    """The spatial inertia Pinocchio carries on the joint that moves a link (link frame)."""
    return model.pin_model.inertias[model.pin_model.getJointId(joint_name)]


def upright(model):
    """Pinocchio data of the model upright, all joint angles 0 (the anatomical standing posture)."""
    data = model.pin_model.createData()
    q = model.neutral_q(np.zeros(model.n))
    pin.framesForwardKinematics(model.pin_model, data, q)
    return q, data


# -- inertial parameters ---------------------------------------------------------------------
@pytest.mark.parametrize("height, mass, sex", PEOPLE)
def test_segment_masses_sum_to_the_body_mass(height, mass, sex):
    model = human_model(height, mass, sex)
    links = sum(inertia.mass for inertia in model.pin_model.inertias)
    assert links == pytest.approx(mass, rel=1e-12, abs=0)
    assert model.total_mass == pytest.approx(mass, rel=1e-12, abs=0)
    assert model.n == 18 and model.joint_labels == JOINT_LABELS


def test_thigh_of_a_180_m_80_kg_male_is_de_levas():
    """de Leva (1996) Table 4, male thigh (HJC to KJC): 14.16 % of the body mass, its mass centre
    40.95 % of its length from the hip, radii of gyration 32.9 % (sagittal), 32.9 % (transverse),
    14.9 % (longitudinal) of its length; its mean length 422.2 mm at his sample's mean stature of
    1741 mm, so 422.2 / 1741 = 0.2425 of stature."""
    model = human_model(1.80, 80.0, "male")
    mass = 0.1416 * 80.0                       # = 11.328 kg
    length = 422.2 / 1741.0 * 1.80             # = 0.2425 x 1.80 = 0.43651 m
    r_sagittal = 0.329 * length                # = 0.14361 m
    moment = mass * r_sagittal ** 2            # = 11.328 x 0.14361^2 = 0.23363 kg m^2
    assert (mass, length) == pytest.approx((11.328, 0.43651), abs=1e-5)
    assert round(mass, 2) == 11.33 and round(moment, 4) == 0.2336  # the numbers
    for side in ("right", "left"):
        thigh = link_inertia(model, f"{side}_hip_pitch")
        assert thigh.mass == pytest.approx(mass, rel=1e-12)
        # the mass centre on the hip-knee line, 40.95 % of the length below the hip joint
        assert thigh.lever == pytest.approx([0.0, 0.0, -0.4095 * length], abs=1e-12)
        # about its mass centre, link axes x (antero-posterior), y (medio-lateral), z (long axis)
        expected = np.diag([moment, mass * (0.329 * length) ** 2, mass * (0.149 * length) ** 2])
        assert np.allclose(thigh.inertia, expected, rtol=1e-12, atol=0)
        # the knee joint is one thigh length below the hip joint
        knee = model.pin_model.jointPlacements[model.pin_model.getJointId(f"{side}_knee")]
        assert knee.translation == pytest.approx([0.0, 0.0, -length], abs=1e-12)


FEMALE_SUM = 6.68 + 42.57 + 2 * (2.55 + 1.38 + 0.56 + 14.78 + 4.81 + 1.29)  # = 99.99 %: rounding in the table


@pytest.mark.parametrize("joint, length_mm, mass_pct, com_pct, radii_pct", [
    # de Leva (1996) Table 4, female: thigh HJC-KJC, shank KJC-LMAL, upper arm SJC-EJC
    ("right_hip_pitch", 368.5, 14.78, 36.12, (36.9, 36.4, 16.2)),
    ("left_knee", 432.3, 4.81, 44.16, (27.1, 26.7, 9.3)),
    ("right_shoulder_pitch", 275.1, 2.55, 57.54, (27.8, 26.0, 14.8)),
])
def test_female_segments_are_de_levas(joint, length_mm, mass_pct, com_pct, radii_pct):
    """The female table's masses sum to 99.99 %: each is divided by that sum so the segments make
    up the body's mass (the 1e-4 relative difference would otherwise be missing weight)."""
    height, mass = 1.68, 62.0
    model = human_model(height, mass, "female")
    length = length_mm / 1735.0 * height     # de Leva's female sample stature: 1735 mm
    m = mass * mass_pct / FEMALE_SUM
    assert FEMALE_SUM == pytest.approx(99.99, abs=1e-9)
    inertia = link_inertia(model, joint)
    assert inertia.mass == pytest.approx(m, rel=1e-12)
    assert inertia.lever == pytest.approx([0.0, 0.0, -com_pct / 100 * length], abs=1e-12)
    expected = np.diag([m * (r / 100 * length) ** 2 for r in radii_pct])
    assert np.allclose(inertia.inertia, expected, rtol=1e-12, atol=0)


def test_foot_and_sole_from_de_levas_foot_length_and_the_width_ratio():
    """Male foot (HEEL to TTIP) 258.1 mm at 1741 mm, 1.37 %, mass centre 44.15 % from the heel; the
    sole runs heel to toe tip, 0.055 x stature wide, 0.039 x stature below the ankle (Drillis and
    Contini's ratios); the heel a quarter of the foot length behind the ankle."""
    height, mass = 1.80, 80.0
    model = human_model(height, mass, "male")
    length = 258.1 / 1741.0 * height
    for sole in model.soles:
        assert (sole.length, sole.width) == pytest.approx((length, 0.055 * height), rel=1e-12)
        assert sole.center == pytest.approx((0.25 * length, 0.0, -0.039 * height), abs=1e-12)
    foot = link_inertia(model, "right_ankle_roll")
    assert foot.mass == pytest.approx(0.0137 * mass, rel=1e-12)
    # along the heel-to-toe line, 44.15 % of the length from the heel (at x = -length / 4)
    assert foot.lever[0] == pytest.approx(-0.25 * length + 0.4415 * length, abs=1e-12)
    m = 0.0137 * mass  # the foot's long axis is x: longitudinal 12.4 % about x, transverse 24.5 % about y
    expected = np.diag([m * (0.124 * length) ** 2, m * (0.245 * length) ** 2, m * (0.257 * length) ** 2])
    assert np.allclose(foot.inertia, expected, rtol=1e-12, atol=0)


def test_trunk_lumps_head_and_upper_and_middle_trunk():
    """The trunk link (the basic body, its frame at its mass centre) is de Leva's head + UPT + MPT,
    the pelvis his LPT, the forearm his forearm + hand (male, % of body mass)."""
    mass = 75.0
    model = human_model(1.75, mass, "male")
    trunk = link_inertia(model, "root_joint")
    assert trunk.mass == pytest.approx((6.94 + 15.96 + 16.33) / 100 * mass, rel=1e-12)
    assert trunk.lever == pytest.approx([0, 0, 0], abs=1e-12)
    assert link_inertia(model, "waist_roll").mass == pytest.approx(0.1117 * mass, rel=1e-12)
    assert link_inertia(model, "right_elbow").mass == pytest.approx((0.0162 + 0.0061) * mass, rel=1e-12)
    # parallel axes, with the parts where the module docstring puts them: the waist joint at the
    # omphalion, MPT above it to the xiphoid, UPT to the suprasternale (the shoulder joints'
    # height), the head's mass centre 59.76 % of its length below the vertex (at the stature)
    height = 1.75
    pm = model.pin_model
    z_waist = pm.jointPlacements[pm.getJointId("waist_pitch")].translation[2]       # trunk frame
    z_shoulder = pm.jointPlacements[pm.getJointId("right_shoulder_pitch")].translation[2]
    _, data = upright(model)
    sole = min(data.oMf[f].translation[2] for ids in model.corner_frame_ids for f in ids)
    z_vertex = height - (data.oMi[1].translation[2] - sole)
    L = {name: mm / 1741 * height for name, mm in (("head", 203.3), ("upt", 170.7), ("mpt", 215.5))}
    assert z_shoulder - z_waist == pytest.approx(L["mpt"] + L["upt"], abs=1e-12)
    parts = [  # (mass kg, mass-centre z in the trunk frame, r_sag, r_lon as fractions, length)
        (0.0694 * mass, z_vertex - 0.5976 * L["head"], 0.362, 0.312, L["head"]),
        (0.1596 * mass, z_shoulder - 0.2999 * L["upt"], 0.716, 0.659, L["upt"]),
        (0.1633 * mass, z_waist + L["mpt"] - 0.4502 * L["mpt"], 0.482, 0.468, L["mpt"]),
    ]
    assert sum(m * z for m, z, *_ in parts) == pytest.approx(0.0, abs=1e-12)  # the frame is at their mass centre
    assert trunk.inertia[0, 0] == pytest.approx(sum(m * (rs * l) ** 2 + m * z ** 2 for m, z, rs, _, l in parts),
                                                rel=1e-12)
    assert trunk.inertia[2, 2] == pytest.approx(sum(m * (rl * l) ** 2 for m, _, _, rl, l in parts), rel=1e-12)


@pytest.mark.parametrize("sex", ["male", "female"])
def test_standing_mass_centre_height_is_in_the_published_range(sex):
    """Whole-body mass centre in upright standing at 0.55 to 0.57 of stature (the range the issue
    cites for standing adults), taken to its two digits' rounding, 0.545..0.575. Measured: male
    0.5715, female 0.5518; the same for every stature (everything scales with it)."""
    ratios = []
    for height, mass in ((1.60, 55.0), (1.80, 80.0), (2.0, 100.0)):
        model = human_model(height, mass, sex)
        q, data = upright(model)
        com = pin.centerOfMass(model.pin_model, model.pin_model.createData(), q)
        sole = min(data.oMf[f].translation[2] for ids in model.corner_frame_ids for f in ids)
        ratios.append((com[2] - sole) / height)
        assert model.height(np.zeros(model.n)) == pytest.approx(height, abs=1e-12)  # the vertex at the stature
    assert 0.545 <= ratios[0] <= 0.575
    assert np.ptp(ratios) < 1e-12


def test_soft_contact_spheres_cover_the_body_and_stay_off_the_floor_standing():
    """The head is a sphere up to the vertex, the trunk a box, limbs cylinders: the spheres reach
    the stature's top, and standing in "stand" on the floor none but the soles' own (inactive
    while the soles are rigid) touches."""
    height = 1.80
    model = human_model(height, 80.0, "male")
    soft = SoftContact.of_model(model)
    q, data = upright(model)
    pin.forwardKinematics(model.pin_model, data, q)
    centers = soft.sphere_centers(data)
    sole = min(data.oMf[f].translation[2] for ids in model.corner_frame_ids for f in ids)
    assert np.max(centers[:, 2] + soft.radius) - sole == pytest.approx(height, abs=1e-12)
    links = set(soft.links)
    assert {"trunk", "pelvis", "right_thigh", "left_shank", "right_upper_arm", "left_forearm"} <= links
    body = soft.sole_of < 0
    assert np.min(centers[body, 2] - soft.radius[body]) - sole > 0.02  # m: nothing of the body near the floor


# -- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize("height, mass, sex, words", [
    (0.9, 70, "male", "height"), (2.4, 70, "male", "height"), (float("nan"), 70, "male", "height"),
    (1.8, 19.9, "male", "mass"), (1.8, 251, "female", "mass"), (1.8, float("inf"), "female", "mass"),
    (1.8, 70, "robot", "sex"), (1.8, 70, None, "sex"), ("tall", 70, "male", "number"),
])
def test_bad_person_is_refused_with_the_fix(height, mass, sex, words):
    with pytest.raises(ValueError, match=words) as info:
        human_model(height, mass, sex)
    assert any(fix in str(info.value) for fix in ("1.0..2.3", "20..250", "'male', 'female'", "numbers"))


@pytest.mark.slow
@pytest.mark.parametrize("args, words", [
    (["--height", "1.8", "--mass", "80", "--sex", "robot"], "sex 'robot'"),
    (["--height", "180", "--mass", "80", "--sex", "male"], "1.0..2.3 m"),
    (["--height", "1.8", "--mass", "-5", "--sex", "male"], "20..250 kg"),
    (["--height", "1.8", "--mass", "nan", "--sex", "female"], "finite"),
    (["--mass", "80", "--sex", "male"], "needs --height"),
    (["--height", "1.8", "--mass", "80", "--sex", "male", "--urdf", "x.urdf"], "leave out --urdf"),
    (["--height", "1.8", "--mass", "80", "--sex", "male", "--support", "4"], "support 4"),
    (["--mass", "80", "--sex", "male"], "need --human"),  # without --human (dropped below)
])
def test_cli_refuses_bad_people_with_exit_code_2(args, words, tmp_path):
    human = [] if words == "need --human" else ["--human"]
    proc = flier("build", *human, *args, "--dest", tmp_path)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert words in proc.stderr and "Traceback" not in proc.stderr
    assert not list(tmp_path.glob("*.fmu"))


# -- Human.fmu -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def human_fmu(tmp_path_factory):
    dest = tmp_path_factory.mktemp("human_fmu")
    proc = flier("build", "--human", "--height", "1.80", "--mass", "80", "--sex", "male", "--dest", dest)
    assert proc.returncode == 0, proc.stderr
    return dest / "Human.fmu"


def test_human_fmu_has_fliers_variables(human_fmu):
    assert validate_fmu(str(human_fmu)) == []
    md = read_model_description(str(human_fmu))
    assert md.coSimulation.modelIdentifier == "Human"
    flier_interface = [(p.name, p.causality) for p in CoSimFlier(paper_humanoid()).ports]
    assert [(v.name, v.causality) for v in md.modelVariables] == flier_interface
    starts = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    model = human_model(1.80, 80.0, "male")
    for j in range(1, 19):  # the "stand" posture and the holding gains of human_model by default
        assert starts[f"q_ref[{j}]"] == STAND_POSTURE[j - 1] and starts[f"initial.q[{j}]"] == STAND_POSTURE[j - 1]
        assert starts[f"k[{j}]"] == pytest.approx(model.k[j - 1], rel=1e-12)
    assert starts["support"] == 3 and starts["initial.height"] == 0.0


def test_human_fmu_stands_half_a_second_on_still_ground(human_fmu):
    """Through fmpy, 10 ms steps: both soles FULL throughout, no impact, ZMP = CoP (1e-9 m: two
    formulas, the multibody one and the reactions', agree to round-off, measured 4e-16 m); the
    vertical reactions carry m (g + a_z), a_z the mass centre's acceleration by central
    differences of com.vz over 20 ms (after the first 50 ms; to 1 % of m a_z: the error of those
    differences, (lambda h)^2/6 = 0.2 % for the transient's slow mode, lambda = 11 /s, is the most
    of it; 1e-7 of the weight, 7.8e-5 N, for the integration's own resolution at rtol 1e-10: the
    kernel's DOP853 steps and scipy's, sequences that differ by round-off, leave residuals up to
    1.4e-5 N where m a_z is 4e-4 N), and at 0.5 s, at rest, m g to 1e-5 of it (measured 4e-7: the
    last of the sag onto the PD joints, com.vz 4e-7 m/s)."""
    mass = 80.0
    s = Slave(human_fmu, "person").init()
    com0 = np.array([s.get(f"com.{a}") for a in "xyz"])
    t, vz, fz = [], [], []
    for _ in range(50):
        s.step(0.01)
        assert s.get("right_foot.contact") == 1 and s.get("left_foot.contact") == 1
        assert abs(s.get("zmp.x") - s.get("cop.x")) < 1e-9 and abs(s.get("zmp.y") - s.get("cop.y")) < 1e-9
        t.append(s.t)
        vz.append(s.get("com.vz"))
        fz.append(s.get("right_foot.fz") + s.get("left_foot.fz"))
    assert s.get("impacts") == 0 and s.get("soft.contacts") == 0 and s.get("fallen") == 0
    assert s.get("platform_wrench.fz") == pytest.approx(-fz[-1], rel=1e-12)
    weight = mass * GRAVITY
    t, vz, fz = map(np.array, (t, vz, fz))
    a_z = (vz[2:] - vz[:-2]) / (t[2:] - t[:-2])
    residual = fz[1:-1] - mass * (GRAVITY + a_z)
    late = t[1:-1] > 0.05  # the first 50 ms hold the fast modes of the PD joints, which 10 ms differences miss
    assert np.all(np.abs(residual[late]) <= 1e-2 * mass * np.abs(a_z[late]) + 1e-7 * mass * GRAVITY), \
        (residual / (mass * a_z))[late]
    assert abs(fz[-1] - weight) < 1e-5 * weight
    assert 0.545 < s.get("com.z") / 1.80 < 0.575
    # the sag onto the PD joints: measured 0.24 mm (1/30 of the gravity moment's lever, by the gains' rule)
    assert np.linalg.norm([s.get(f"com.{a}") for a in "xyz"] - com0) < 1e-3
    s.close()


# -- the comparison table in README.md -------------------------------------------------------
def test_segment_mass_comparison_writes_plot_and_table(tmp_path):
    """human.urdf's total against the sum of its <mass> elements read from the XML text; the
    OpenSim gait2392 total against its documented 75.16 kg; our column against human_model."""
    import xml.etree.ElementTree as ET

    from flier_model.models import example_robot_data_file
    from flier_model.models.human_comparison import comparison, main

    labels, table = comparison(1.80, 80.0, "male")
    urdf = ET.parse(example_robot_data_file("human_description/robots/human.urdf")).getroot()
    xml_total = sum(float(m.get("value")) for m in urdf.iter("mass"))
    assert table["human.urdf"][-1][0] == pytest.approx(xml_total, rel=1e-12)
    assert table["OpenSim gait2392"][-1][0] == pytest.approx(75.16, abs=0.005)
    ours = table["this model (1.8 m, 80 kg, male)"]
    assert ours[labels.index("thigh (each)")] == pytest.approx((0.1416 * 80, 14.16), rel=1e-12)
    # the rows and both sides add up to each model's total (the arms are in gait2392's torso)
    for cells in table.values():
        paired = [2 if "(each)" in label else 1 for label in labels[:-1]]
        assert sum(p * c[0] for p, c in zip(paired, cells[:-1]) if c[0] is not None) == pytest.approx(cells[-1][0],
                                                                                                       rel=1e-12)
    assert main(["--out", str(tmp_path)]) == 0
    assert (tmp_path / "segment_masses.png").stat().st_size > 10_000
    assert "| thigh (each) | 11.33 kg, 14.16 %" in (tmp_path / "segment_masses.md").read_text()


# -- a collapse ends on the spheres ------------------------------------------------------------
@pytest.mark.slow
def test_a_person_who_collapses_lies_on_the_spheres_and_compliant_soles_stay_compliant():
    """Knees and hips too weak to stand (k = 20 N m/rad, b = 5 N m s/rad): the person buckles and
    falls, its soles tip onto edges and corners and, where no rigid contact is consistent, go on
    in compliant contact. A compliant sole is carried by its spheres: no later impact (of the
    other sole) may re-attach it rigidly, which used to make hand-off and re-attachment alternate
    at one instant until max_events (a 'compliant' event every 2e-7 s). Ends lying: the mass
    centre below a third of its standing height, every sphere shallower than the bound of one
    sphere storing the whole fall's energy (SoftContact.impact_penetration_bound; measured 14 mm
    against 54 mm)."""
    from flier_model.objects import ContactObject
    from flier_model.simulator import Settings, Simulator, place_on_object

    model = human_model(1.80, 80.0, "male", k=[20.0] * 18, b=[5.0] * 18)
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj)
    soft = SoftContact.of_model(model)
    pm = model.pin_model
    com0 = pin.centerOfMass(pm, pm.createData(), q)[2]
    sim = Simulator(model, obj, q, v, soft=soft, settings=Settings(max_events=1000))
    deepest = 0.0

    def sample(ev):
        nonlocal deepest
        deepest = max(deepest, ev.soft.penetration if getattr(ev, "soft", None) is not None else 0.0)

    sim.advance(1.6, sample_times=list(np.arange(1, 161) * 0.01), on_sample=sample)
    assert sim.t == pytest.approx(1.6) and sim.stopped is None
    for sole in model.soles:
        kinds = [e.kind for e in sim.events if e.sole == sole.name]
        if "compliant" in kinds:
            assert kinds.count("compliant") == 1 and kinds[-1] == "compliant", kinds[-5:]
    # which soles go compliant depends on the fall's round-off (measured: both at 1.0546 s with
    # scipy's steps, the left one with the kernel's): at least one, and each stays so
    assert sim.compliant and sim.compliant <= {0, 1}
    assert pin.centerOfMass(pm, pm.createData(), sim.q)[2] < com0 / 3
    assert 0 < deepest < soft.impact_penetration_bound(com0), deepest


@pytest.mark.slow
def test_case_files_name_the_paper_humanoids_postures_for_human_fmu(human_fmu, tmp_path):
    """The master maps the modelIdentifier Human to the paper humanoid's named postures: "demo"
    (left leg lifted, knee 1.2 rad) reaches the FMU as initial.q."""
    from co_sim.master import run_case
    from flier_model.models.paper_humanoid import DEMO_POSTURE

    case = tmp_path / "person.toml"
    case.write_text(f'''description = "a person in the demonstration's posture"
stop_time = 0.02
step = 0.01

[[fmu]]
name = "person"
path = "{human_fmu.as_posix()}"
[fmu.parameters]
"initial.q" = "demo"
q_ref = "demo"
support = 1
''')
    result = run_case(case, progress=False)
    assert result.completed, result.message
    first = dict(zip(result.columns, result.rows[0]))
    for j in range(1, 19):
        assert first[f"person.q[{j}]"] == pytest.approx(DEMO_POSTURE[j - 1], abs=1e-9)
