"""The papers' results: the Sec. 6 verification, the Bioloid squat, figures, animation, report."""
import re
import shutil
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from flier_model.plots import Result, _pyplot, figures, phases, report, write_figures
from flier_model.scenarios import scenario
from flier_model.verification import KEY, SemiInverse, verify


@pytest.fixture(scope="module")
def verification():
    return verify(samples=101)


def test_semi_inverse_synthesis_keeps_the_zmp_at_the_foot_origin(verification):
    assert np.max(np.abs(verification.zmp_classical)) < 1e-9  # the synthesis does what it claims
    assert verification.max_deviation < 1e-6                   # the general model agrees (exact: ~1e-11)
    q = verification.q
    assert np.ptp(q[:, 0]) > 0.05 and np.ptp(q[:, 1]) > 1e-3   # the waist did compensate
    for j in range(18):
        if j not in KEY and j > 1:
            assert np.ptp(q[:, j]) == 0.0                      # the constant joints stayed constant


def test_rerooted_model_matches_the_flier_statically():
    """The fixed-base model rooted at the foot has the flier's mass distribution: the static
    ZMP of random postures agrees with the flier's (placed with the right sole flat)."""
    from flier_model.models import paper_humanoid
    from flier_model.objects import ContactObject
    from flier_model.simulator import place_on_object
    from flier_model.zmp import gravito_inertial_wrench
    classical, model = SemiInverse(), paper_humanoid()
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = rng.uniform(-0.4, 0.4, 18)
        qf, _ = place_on_object(model, ContactObject.ground(), joints=q, level_sole="right_foot")
        data = model.pin_model.createData()
        pin.framesForwardKinematics(model.pin_model, data, qf)
        sole = data.oMf[model.sole_frame_ids[0]].translation
        F, n = gravito_inertial_wrench(model.pin_model, data, qf, np.zeros(24), np.zeros(24), sole)
        assert np.allclose([-n[1] / F[2], n[0] / F[2]], classical.zmp(q, np.zeros(18), np.zeros(18)), atol=1e-12)


@pytest.mark.slow
def test_flier_verify_prints_the_deviation_and_writes_figs_4_to_6(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "co_sim.cli", "verify", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    value = float(re.search(r"deviation of the general model = ([0-9.e+-]+) m", proc.stdout).group(1))
    assert value < 1e-6
    for name in ("fig04_key_joints", "fig05_compensation", "fig06_zmp_deviation"):
        assert (tmp_path / f"{name}.png").stat().st_size > 1000 and (tmp_path / f"{name}.svg").is_file()


@pytest.fixture(scope="module")
def squat():
    sc = scenario("bioloid-squat")
    sim = sc.simulator()
    from flier_model.results import run_and_record
    result = run_and_record(sim, sc.t_end, dt=0.02, progress=False, extra=sc.extra)
    return sc, sim, result


def test_bioloid_squat_torques_match_rnea_with_the_reactions_as_external_forces(squat):
    sc, sim, result = squat
    model = sc.model
    pm = model.pin_model
    data = pm.createData()
    for t in (0.3, 0.9, 1.5):
        sim2 = sc.simulator()
        sim2.advance(t)
        ev = sim2.current()
        fext = [pin.Force.Zero() for _ in range(pm.njoints)]
        pin.framesForwardKinematics(pm, data, ev.q)
        for i, r in enumerate(ev.reactions):
            fk = ev.feet[i]
            jid = pm.frames[model.sole_frame_ids[i]].parentJoint
            world = pin.Force(r.force, r.torque + np.cross(fk.p_center, r.force))  # about the world origin
            fext[jid] = data.oMi[jid].actInv(world)
        tau = pin.rnea(pm, data, ev.q, ev.v, ev.a, fext)
        assert np.max(np.abs(tau[:6])) < 1e-9          # the basic body is not driven
        assert np.max(np.abs(tau[6:] - ev.tau)) < 1e-9  # the joint torques are the PD torques


def test_bioloid_squat_zmp_equals_cop_inside_the_support_polygon(squat):
    sc, _, result = squat
    zx, zy = result.column("zmp.x"), result.column("zmp.y")
    assert np.max(np.abs(zx - result.column("cop.x"))) < 1e-9 and np.max(np.abs(zy - result.column("cop.y"))) < 1e-9
    from flier_model.models.bioloid import HIP_HALF_SPACING, SOLE_LENGTH, SOLE_WIDTH
    assert np.all(np.abs(zx) < SOLE_LENGTH / 2) and np.all(np.abs(zy) < HIP_HALF_SPACING + SOLE_WIDTH / 2)
    dz = result.column("hip_mid.dz")
    assert dz.min() < -0.005 and abs(dz[-1]) < 0.2 * abs(dz.min())  # down and up again
    assert not result.events  # double support throughout
    tau = np.array([result.column(f"tau[{j}]") for j in range(1, 11)])
    assert np.allclose(tau[:5], tau[5:], atol=1e-9)  # both legs alike in a symmetric squat


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("demo")
    scenario("paper-drop").run(dt=0.005, t_end=1.0, progress=False).write(d)
    return d


def _phases_from_event_log(result: Result) -> list[tuple]:
    chars = {s: int(result.columns[f"{s}.contact"][0]) for s in result.soles()}
    names = {"NONE": 0, "FULL": 1, "EDGE": 2, "CORNER": 3}
    seq = [tuple(chars.values())]
    by_time = {}
    for e in result.events:
        if e["sole"]:
            by_time.setdefault(float(e["t"]), []).append(e)
    for t in sorted(by_time):
        for e in by_time[t]:
            chars[e["sole"]] = names[e["after"]]
        if tuple(chars.values()) != seq[-1]:
            seq.append(tuple(chars.values()))
    return seq


@pytest.mark.slow
def test_figures_shade_the_phases_of_the_event_log_and_table1_is_the_impact(demo_dir):
    result = Result.load(demo_dir)
    expected = _phases_from_event_log(result)
    assert [p[2] for p in phases(result)] == expected and len(expected) == 3  # flight, full sole, edge
    figs = figures(result)
    for name in ("fig09_joint_coordinates", "fig10_joint_velocities", "fig11_base_coordinates", "fig15_edge_rotation"):
        ax = figs[name].axes[0]
        shaded = [p for p in ax.patches if p.get_label() == "_phase"]
        assert len(shaded) == len(expected), name
        assert len([ln for ln in ax.lines if ln.get_label() == "_impact"]) == len(result.impacts)
    import json
    imp = json.loads((demo_dir / "impacts.json").read_text())["impacts"][0]
    cells = figs["table1_impact"].axes[0].tables[0].get_celld()
    values = [float(cells[(k, 1)].get_text().get_text()) for k in range(1, 7)]
    want = imp["sole_impulses"]["right_foot"]["force"] + imp["sole_impulses"]["right_foot"]["torque"]
    assert np.allclose(values, want, atol=1e-4)
    titles = [ax.get_title() for ax in figs["fig08_filmstrip"].axes if ax.get_title()]
    assert titles[0] == f"t = {result.t[0]:.3f} s" and titles[-1] == f"t = {result.t[-1]:.3f} s"  # the whole run
    for fig in figs.values():
        _pyplot().close(fig)
    paths = write_figures(result)
    assert {"fig08_filmstrip", "fig13_14_zmp_cop", "fig16_reactions", "joint_torques", "table1_impact"} <= set(paths)
    assert all(p.stat().st_size > 1000 for files in paths.values() for p in files)


def test_animation_has_frames(demo_dir):
    from PIL import Image

    from flier_model.plots import animation
    gif = Image.open(animation(Result.load(demo_dir), demo_dir / "a.gif", fps=10))
    assert gif.n_frames == 11  # 1.0 s at 10 frames per second, both ends


@pytest.mark.slow
def test_report_is_self_contained_and_loads_in_headless_chromium(demo_dir):
    path = report(Result.load(demo_dir))
    page = path.read_text()
    assert "http://" not in page and "https://" not in page and "src=\"data:image/gif;base64," in page
    assert page.count("<tr>") > 20 and "Table 1" in page
    assert page.index("<img ") < page.index("<table>")  # users look before they read
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    assert chromium, ("Debian's chromium is needed for this test: apt-get install chromium "
                      "(make test installs it: .ci/ensure-chromium)")
    proc = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                           "--disable-background-networking", "--disable-component-update", "--disable-sync",
                           f"--user-data-dir={demo_dir / 'chromium-profile'}", "--virtual-time-budget=10000",
                           "--dump-dom", path.resolve().as_uri()], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-2000:]
    body = re.search(r"<body([^>]*)>", proc.stdout).group(1)
    n_images = page.count("<img ")
    assert f'data-images="{n_images}"' in body and 'data-images-loaded="true"' in body
