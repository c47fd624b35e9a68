"""The friction modes solved with the dynamics (flier_model/friction_solve.py, issue 19).

Oracles: a scan of the slip direction with a root finder (no Newton step, no Jacobian) for one
contact whose tangential and normal rows are coupled; a box sliding across an incline with
mu = tan(theta), whose speed obeys v (1 + cos phi) = const while its direction turns downhill;
and the paper humanoid on a deck whose acceleration ramps until both soles slip: the normal load
continuous through the onset, the soles' reactions mirror images, the onset at mu_s.
"""
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

from co_sim.master import run_case
from flier_model.dynamics import minimum_norm_solve
from flier_model.friction import Friction
from flier_model.friction_solve import ContactBlock, solve_modes
from flier_model.models import paper_humanoid, rigid_box
from flier_model.objects import ContactObject, polynomial_motion
from flier_model.simulator import Simulator, place_on_object
from flier_model.soft_contact import SoftContact
from flier_model.spatial import GRAVITY as g


def coupled_corner(push):
    """A corner contact (rows x, y, n) with a Delassus operator that couples all three rows."""
    rng = np.random.default_rng(7)
    A = rng.normal(size=(3, 3)) * 0.3 + np.eye(3)
    W = A @ A.T  # symmetric positive definite, off-diagonal coupling ~0.3
    y0 = np.array([push[0], push[1], -g])  # pressed onto the surface by g, pushed sideways
    return W, y0


def scanned_directions(W, y0, mu):
    """Every slip direction d = (cos a, sin a) whose friction -mu F_n d gives an acceleration
    along d: for each a the normal force from the normal row alone (a linear equation), then the
    roots in a of w_dot x d with w_dot . d > 0, bracketed on a fine grid and located by brentq."""
    def w_dot(a):
        d = np.array([math.cos(a), math.sin(a)])
        col = np.array([-mu * d[0], -mu * d[1], 1.0])
        fn = -y0[2] / (W[2] @ col)
        return W[:2] @ (fn * col) + y0[:2], d, fn

    def cross(a):
        w, d, _ = w_dot(a)
        return w[0] * d[1] - w[1] * d[0]

    grid = np.linspace(0.0, 2 * math.pi, 3601)
    roots = []
    for a0, a1 in zip(grid[:-1], grid[1:]):
        if cross(a0) * cross(a1) < 0:
            a = brentq(cross, a0, a1, xtol=1e-15)
            w, d, fn = w_dot(a)
            if w @ d > 0 and fn > 0:
                roots.append(d)
    return roots


@pytest.mark.parametrize("push", [(30.0, 10.0), (-4.0, 25.0)])
def test_slip_from_rest_takes_the_direction_a_scan_finds(push):
    W, y0 = coupled_corner(push)
    mu = 0.4
    roots = scanned_directions(W, y0, mu)
    assert len(roots) == 1  # this coupling is far from Painleve's: one consistent slip
    block = ContactBlock(0, 3, (0, 1), 0.0, mu, mu)
    solution = solve_modes(W, y0, [block], force_tolerance=1e-9, arm=1e-12)
    assert solution.consistent and solution.modes == ["slip"]
    assert np.linalg.norm(solution.directions[0] - roots[0]) < 1e-9
    # the sticking reaction's direction -f/|f| (the former assumption) is not the answer here
    F_stick = np.linalg.solve(W, -y0)
    assumed = -F_stick[:2] / np.linalg.norm(F_stick[:2])
    assert np.linalg.norm(assumed - roots[0]) > 1e-2


def test_a_contact_inside_its_cone_sticks_with_the_sticking_reaction():
    W, y0 = coupled_corner((0.5, -0.3))
    block = ContactBlock(0, 3, (0, 1), 0.0, 0.4, 0.3)
    solution = solve_modes(W, y0, [block], force_tolerance=1e-9, arm=1e-12)
    assert solution.consistent and solution.modes == ["stick"]
    assert np.allclose(solution.F, np.linalg.solve(W, -y0), rtol=1e-12, atol=1e-12)


def test_mu_s_above_mu_k_a_contact_outside_the_static_cone_slips_at_mu_k():
    """Between the cones (|f_stick| > mu_s F_n): it slips, and its friction is mu_k F_n."""
    W, y0 = coupled_corner((30.0, 10.0))
    block = ContactBlock(0, 3, (0, 1), 0.0, 0.4, 0.3)
    solution = solve_modes(W, y0, [block], force_tolerance=1e-9, arm=1e-12)
    assert solution.modes == ["slip"]
    F = solution.F
    assert np.linalg.norm(F[:2]) == pytest.approx(0.3 * F[2], rel=1e-10)
    assert np.linalg.norm(solution.directions[0] - scanned_directions(W, y0, 0.3)[0]) < 1e-9


def random_contacts(rng):
    """Two FULL contacts (rows x, y, n, rx, ry, rz: the torsion last) on a random symmetric
    positive definite Delassus operator, their sticking reactions pressing with a random
    tangential part (the first's at times on its static cone's edge, mu_s = 0.6), each contact at
    rest, must-slip or already sliding (a random direction)."""
    A = rng.normal(size=(12, 12)) * 0.4 + np.eye(12)
    W = A @ A.T
    F_target = np.concatenate([[rng.normal() * 60, rng.normal() * 60, rng.uniform(-50, 400)] +
                               list(rng.normal(size=3) * 10) for _ in range(2)])
    edge = rng.uniform() < 0.3
    if edge:  # the first contact's sticking reaction on its static cone's edge, the second's well inside
        f = rng.normal(size=3)
        F_target[2], F_target[8] = abs(F_target[2]) + 50.0, 300.0
        F_target[[0, 1, 5]] = f / np.linalg.norm(f) * 0.6 * F_target[2] * np.array([1.0, 1.0, 0.05])
        F_target[[6, 7, 11]] *= 0.1
    y0 = -W @ F_target
    blocks = []
    for start in (0, 6):
        kind = "rest" if edge else rng.choice(["rest", "rest", "must", "sliding"])
        d = rng.normal(size=3)
        blocks.append(ContactBlock(start, 6, (0, 1, 5), 0.05, 0.6, float(rng.uniform(0.3, 0.6)),
                                   sliding=d / np.linalg.norm(d) if kind == "sliding" else None,
                                   must_slip=kind == "must"))
    return W, y0, blocks


def test_the_split_search_stopping_early_chooses_what_the_whole_search_chooses():
    """solve_modes stops at the first consistent split with no contact on its cone's edge; every
    split solved and the same choice applied (friction_solve._choice) gives the same solution,
    on random two-contact systems that stick, slip, or have no consistent split."""
    from flier_model import friction_solve as fs

    rng = np.random.default_rng(11)
    outcomes, edges = set(), 0
    for _ in range(120):
        W, y0, blocks = random_contacts(rng)
        tol, arm = 1e-6, 1e-9
        solution = solve_modes(W, y0, blocks, force_tolerance=tol, arm=arm)
        F_stick = minimum_norm_solve(W, -y0)  # solve_modes' start
        at_rest = [i for i, b in enumerate(blocks) if b.sliding is None]
        forced = frozenset(i for i in at_rest if blocks[i].must_slip)
        every = [fs._candidate(W, y0, blocks, s, F_stick, tol, arm, 1e-7)
                 for s in fs._splits(forced, [i for i in at_rest if i not in forced])]
        best = min(every, key=fs._choice)
        assert solution.consistent == (not best[0])
        assert solution.modes == ["slip" if i in best[4] or b.sliding is not None else "stick"
                                  for i, b in enumerate(blocks)]
        assert np.array_equal(solution.F, best[5]) and solution.residual == best[8]
        outcomes.add((solution.consistent, tuple(solution.modes)))
        edges += any(c[1] > 0 and not c[0] for c in every)  # a consistent split sticking on an edge
    # the systems reach every kind of answer the early stop could get wrong
    assert {(True, ("stick", "stick")), (True, ("slip", "stick")), (True, ("slip", "slip"))} <= outcomes
    assert any(not consistent for consistent, _ in outcomes) and edges > 5
    # a non-finite system is no consistent split to stop at (its NaN residual is inconsistent)
    A = np.random.default_rng(5).normal(size=(12, 12)) * 0.4 + np.eye(12)
    W = A @ A.T
    y0 = -W @ np.array([10, 5, 300, 1, 2, 0.5, 3, -4, 200, 1, -1, 0.2])
    y0[3] = np.nan
    blocks = [ContactBlock(0, 6, (0, 1, 5), 0.05, 0.6, 0.5), ContactBlock(6, 6, (0, 1, 5), 0.05, 0.6, 0.5)]
    try:
        assert not solve_modes(W, y0, blocks, force_tolerance=1e-6, arm=1e-9).consistent
    except np.linalg.LinAlgError:
        pass  # the later splits' least squares refuse it, as the whole search always did


# -- a box sliding across an incline ------------------------------------------------------------
THETA = 0.3   # rad


def test_box_sliding_across_an_incline_turns_downhill_with_v_times_1_plus_cos_phi_constant():
    """mu = tan(theta): along the velocity g sin(theta) (cos phi - 1), across it
    -g sin(theta) sin(phi) (phi from downhill), so v (1 + cos phi) stays v0 (1 + cos phi0). The
    box starts sliding horizontally across the slope (phi0 = 90 deg) at 1 m/s; its direction
    turns continuously (the stored slip direction is re-solved at each turn event) toward
    downhill, its speed tending to v0 / 2."""
    box = rigid_box(length=0.3, width=0.3, height=0.1, mass=2.0)
    obj = ContactObject(polynomial_motion(rpy=(THETA, 0.0, 0.0)))  # slope along -y_O, downhill
    q, v = place_on_object(box, obj, height=0.0)
    R = obj.motion.at(0.0).R
    v0 = 1.0
    v[:3] = R.T @ (R @ np.array([v0, 0.0, 0.0]))  # body axes = deck axes: across the slope
    sim = Simulator(box, obj, q, v, friction=Friction(math.tan(THETA), math.tan(THETA)))
    samples = []

    def record(ev):
        vel = R.T @ (pin.Quaternion(ev.q[6], *ev.q[3:6]).toRotationMatrix() @ ev.v[:3])
        samples.append(vel[:2])

    sim.advance(1.5, sample_times=np.linspace(0.1, 1.5, 15), on_sample=record)
    assert sim.contacts[0].slip is not None
    downhill = np.array([0.0, -1.0])
    phis = []
    for vel in samples:
        speed = np.linalg.norm(vel)
        cos_phi = vel @ downhill / speed
        phis.append(math.acos(cos_phi))
        assert speed * (1 + cos_phi) == pytest.approx(v0, rel=1e-7)
    assert phis[-1] < 0.5 * phis[0] < math.pi / 2  # it has turned well toward downhill


# -- the paper humanoid on a ramping deck ---------------------------------------------------------
RAMP_START, JERK, MU = 1.0, 0.1, 0.03


def ramp_humanoid(axis: int, sign: float, mu_s: float, mu_k: float):
    """Issue 19's stance: every joint at zero, both soles flat, k = 3000, b = 60 (arms 20, 5), a
    deck whose acceleration along `axis` ramps at sign * 0.1 m/s^3 from t = 1 s."""
    model = paper_humanoid(q_reference=np.zeros(18))
    k, b = np.full(18, 3000.0), np.full(18, 60.0)
    k[14:], b[14:] = 20.0, 5.0
    jerk = np.zeros(3)
    jerk[axis] = sign * JERK
    obj = ContactObject(polynomial_motion(jerk=jerk, t0=RAMP_START))
    q, v = place_on_object(model, obj, t=RAMP_START)
    return model, Simulator(model, obj, q, v, t=RAMP_START, k=k, b=b, friction=Friction(mu_s, mu_k),
                            soft=SoftContact.of_model(model))


@pytest.mark.slow
@pytest.mark.parametrize("axis, sign, mu_k", [(0, 1.0, MU), (0, -1.0, 0.025), (1, 1.0, 0.025), (1, -1.0, MU)])
def test_humanoid_soles_slip_together_without_load_collapse(axis, sign, mu_k):
    model, sim = ramp_humanoid(axis, sign, MU, mu_k)
    weight = model.total_mass * g
    t_slip = RAMP_START + MU * g / JERK  # the body's mass centre follows the deck: m a = mu_s m g
    rows = []
    stick_slip = sim.modes[0]

    def record(ev):
        ratio = max(np.linalg.norm(stick_slip.tangential_reaction(c, i, ev)) / ev.reactions[i].normal
                    for i, c in enumerate(ev.contacts))
        rows.append((ev.t, list(ev.reactions), [c.slip is not None for c in ev.contacts], ratio))

    end = t_slip + 0.1
    sim.advance(end, sample_times=np.arange(RAMP_START + 0.005, end, 0.005), on_sample=record)
    slips = [e for e in sim.events if e.kind == "slip"]
    assert sim.stopped is None and not sim.compliant, [e.describe() for e in sim.events]
    symmetric = axis == 0  # a fore-aft ramp keeps the stance symmetric: both soles slip at once
    if symmetric:
        assert [e.kind for e in sim.events] == ["slip", "slip"], [e.describe() for e in sim.events]
        assert slips[0].t == slips[1].t
    else:
        assert slips and {e.kind for e in sim.events} <= {"slip", "stick"}, [e.describe() for e in sim.events]
    mirror = np.array([1, -1, 1, -1, 1, -1])  # (fx, fy, fz, tx, ty, tz): fx, fz, ty equal; fy, tx, tz opposite
    for t, reactions, slipping, ratio in rows:
        assert all(r is not None and r.character.name == "FULL" for r in reactions), t
        normals = [r.normal for r in reactions]
        assert abs(sum(normals) - weight) < 0.02 * weight, (t, normals)  # Sigma fz within 2 % of m g
        if t < slips[0].t:
            assert not any(slipping) and ratio < MU
        if symmetric:
            wrenches = [np.concatenate([r.force, r.torque]) for r in reactions]
            assert np.max(np.abs(wrenches[0] - mirror * wrenches[1])) < 1e-6 * weight, (t, wrenches)
            assert all(slipping) == (t > slips[0].t)
    assert slips[0].detail["ratio"] == pytest.approx(MU, rel=1e-9)
    before = [ratio for t, _, _, ratio in rows if t < slips[0].t]
    assert before[-1] == pytest.approx(MU, rel=0.01)  # the last 5 ms sample before the onset
    if symmetric:  # each sole carries half the weight and half the push: its ratio is a / g
        assert abs(slips[0].t - t_slip) < 0.05
    else:  # a push across the stance unloads one sole, which slips first (the other one later)
        assert slips[0].t < t_slip


# -- the FMU's defaults ---------------------------------------------------------------------------
def test_friction_is_on_by_default_and_a_coefficient_typed_with_it_off_is_refused_by_name():
    from flier_model.cosim import CoSimFlier

    core = CoSimFlier(paper_humanoid())
    assert core.get("friction.model") == 1
    assert core.initialize(0.0) == [] and core.sim.friction is not None
    off = CoSimFlier(paper_humanoid())
    assert off.set("friction.model", 0) and off.set("friction.kinetic", 0.3)
    problems = off.initialize(0.0)
    assert len(problems) == 1 and "friction.kinetic = 0.3" in problems[0] and "friction.model = 1" in problems[0]
    assert off.sim is None
    paper = CoSimFlier(paper_humanoid())
    assert paper.set("friction.model", 0) and paper.initialize(0.0) == [] and paper.sim.friction is None


@pytest.mark.slow
def test_fmu_ramp_both_soles_slip_together_without_load_collapse(fmus):
    """Issue 19's run through fmpy on the built Flier.fmu at 5 ms steps: the platform's fore-aft
    acceleration ramps at 0.1 m/s^3 from t = 1 s (position, velocity and acceleration consistent).
    Every step: Sigma fz within 2 % of m g, the soles' reactions mirror images to 1e-6 of the
    weight; both soles begin to slip in the same step, the friction ratio just before it within
    1 % of mu_s and below it before."""
    from test_fmu import Slave

    from flier_model.friction import mean_distance_in_rectangle
    from flier_model.models.paper_humanoid import SOLE_LENGTH, SOLE_WIDTH

    model = paper_humanoid()
    weight = model.total_mass * g
    rho = mean_distance_in_rectangle(SOLE_LENGTH, SOLE_WIDTH)
    params = {"initial.height": 0.0, "support": 3, "friction.static": MU, "friction.kinetic": MU}
    for j in range(1, 19):
        params |= {f"initial.q[{j}]": 0.0, f"q_ref[{j}]": 0.0, f"k[{j}]": 3000.0 if j <= 14 else 20.0,
                   f"b[{j}]": 60.0 if j <= 14 else 5.0}
    s = Slave(fmus["Flier"]).init(**params)
    h, t_slip = 0.005, RAMP_START + MU * g / JERK
    ratios, slipping_from = [], None
    for k in range(int(round((t_slip + 0.1) / h))):
        tau = max(s.t - RAMP_START, 0.0)
        s.set("platform.x", JERK * tau ** 3 / 6)
        s.set("platform.vx", JERK * tau ** 2 / 2)
        s.set("platform.ax", JERK * tau)
        s.step(h)
        out = s.outputs()
        soles = [{n: out[f"{sole}.{n}"] for n in ("fx", "fy", "fz", "tx", "ty", "tz", "contact", "slip")}
                 for sole in ("right_foot", "left_foot")]
        assert [r["contact"] for r in soles] == [1, 1], (s.t, soles)
        assert abs(soles[0]["fz"] + soles[1]["fz"] - weight) < 0.02 * weight, (s.t, soles)
        for name, sign in zip(("fx", "fy", "fz", "tx", "ty", "tz"), (1, -1, 1, -1, 1, -1)):
            assert abs(soles[0][name] - sign * soles[1][name]) < 1e-6 * weight, (s.t, name, soles)
        slipping = [r["slip"] for r in soles]
        assert slipping[0] == slipping[1], (s.t, soles)
        if slipping[0] and slipping_from is None:
            slipping_from = s.t
        if slipping_from is None:
            ratios.append(max(np.linalg.norm([r["fx"], r["fy"], r["tz"] / rho]) / r["fz"] for r in soles))
    s.close()
    assert slipping_from is not None and abs(slipping_from - t_slip) < 0.05
    assert all(r < MU for r in ratios) and ratios[-1] == pytest.approx(MU, rel=0.01)


SHIP_CASE = Path(__file__).resolve().parent.parent / "co_sim" / "cases" / "ship_sea_state_5.toml"


@pytest.mark.slow
def test_the_ship_case_stands_on_rigid_soles_until_it_falls(fmus):
    """The ship case (sea state 5, friction on) through the master and Flier.fmu: until the body
    falls (5.74 s) no sphere carries it, so no sole is handed to compliant contact, and every
    change of a sole's contact is an event located inside a step (a compliant sole's contact
    changes at the steps' ends). Before: at 4.498 s the left sole slipping at 3e-5 m/s turned
    its stored direction back and forth 16 times within 2e-5 s (the friction's direction leans on
    the stored one below BLEND_SPEED, so each stretch overshot), and both soles were handed to
    compliant contact for "release and re-touch alternate"; such a slow slip that turns now stops
    and its mode is solved with the dynamics (it sticks there)."""
    result = run_case(SHIP_CASE, stop_time=6.0, progress=False)
    assert result.completed, result.message
    col = {n: i for i, n in enumerate(result.columns)}
    fallen = [row[0] for row in result.rows if row[col["flier.fallen"]] == 1]
    assert fallen and 5.0 < fallen[0] < 6.0, fallen[:1]  # it falls, as the case says
    standing = [row for row in result.rows if row[0] < fallen[0]]
    assert all(row[col["flier.soft.contacts"]] == 0 for row in standing)
    h = 0.01
    changes = [t for t, name, _, _ in result.events if name.endswith(".contact") and 0.0 < t < fallen[0]]
    assert len(changes) >= 5
    assert all(abs(t / h - round(t / h)) > 1e-6 for t in changes), changes  # located, not a step's end


@pytest.mark.slow
def test_the_knee_detour_on_a_rolling_platform_completes_on_rigid_contact(fmus):
    """The paper humanoid lands on its right sole (0.145 s); from 0.2 s its right knee reference
    rises 0.3 rad and its shoulder's falls 0.5 rad while the platform rolls 0.02 rad (period 0.4 s),
    1 ms steps through fmpy on Flier.fmu with friction on, to 0.6 s: no sphere carries the sole at
    any step. Before: at 0.354 s the sole went round FULL sticking (its CoP 46 um beyond the front
    edge), the front edge slipping, its rear corners pushed back in (FULL with the edge's slip),
    whose 'stick' event fired at once, across restarts at one instant, and after 12 such changes
    it was handed to compliant contact; the settles at one instant now remember the configurations
    they went through, so the cycle is seen and the larger set kept (a "held" entry)."""
    from test_fmu import Slave

    from flier_model.ports import PLATFORM_SIGNALS

    dt, t_detour, t_end = 1e-3, 0.2, 0.6
    s = Slave(fmus["Flier"], "detour").init(**{"friction.model": 1})
    while s.t < t_detour - 1e-9:
        s.step(dt)
    platform = Slave(fmus["PlatformMotion"], "platform").init(
        **{"roll.amplitude": 0.02, "roll.period": 0.4, "roll.phase": -2 * math.pi * t_detour / 0.4})
    while platform.t < t_detour - 1e-9:
        platform.step(dt)
    s.set("q_ref[6]", s.get("q_ref[6]") + 0.3)
    s.set("q_ref[15]", s.get("q_ref[15]") - 0.5)
    spheres, slipping = [], []
    while s.t < t_end - 1e-9:
        for name in PLATFORM_SIGNALS:
            s.set(name, platform.get(name))
        s.step(dt)
        platform.step(dt)
        spheres.append(s.get("soft.contacts"))
        slipping.append(s.get("right_foot.slip"))
    assert len(spheres) == round((t_end - t_detour) / dt)
    assert max(spheres) == 0, spheres.index(max(spheres))
    assert max(slipping) == 1  # the detour slides the sole (else it proves little)


@pytest.mark.slow
def test_the_man_at_sea_state_5_rocks_to_rest_on_rigid_soles(fmus, monkeypatch):
    """The controlled 1.80 m man of mii_human_sea_state_5.toml through the master (ShipDeck,
    Posture.fmu, Human.fmu) to 15.1 s, his joint references held to zero order over each step
    (reference.hold = 0: with the default first-order hold this run has no see-saw to end; it
    has no contact event at all before 25 s): no sphere carries him at any step before his first
    re-stand. Before: at 14.92 s the soles see-sawed, each slow slap of one sole (impulses of
    1e-5 N s, 2 us apart and closer) tipping the other onto an edge because its carried slip was
    kept, and after 12 changes within 1e-5 s both soles were handed to compliant contact. Now the
    corners are brought to rest together at the sequence's accumulation point and both soles'
    sets and modes are chosen together (ContactAutomaton._settle_jointly): both flat and sticking,
    as the all-stick forces there say (margins of 2 N m and more)."""
    import dataclasses

    from co_sim import standing
    from co_sim.mii import load_mii_case
    from co_sim.standing import simulate_controlled

    real = standing.controlled_case

    def zero_order_hold(*args, **kwargs):
        master_case = real(*args, **kwargs)
        (flier,) = [f for f in master_case["fmu"] if f["name"] == "flier"]
        flier["parameters"]["reference.hold"] = 0
        return master_case

    monkeypatch.setattr(standing, "controlled_case", zero_order_hold)
    case = load_mii_case(SHIP_CASE.parent / "mii_human_sea_state_5.toml")
    run = simulate_controlled(dataclasses.replace(case, duration=15.1), progress=False)
    result = run.cosim
    assert result.completed, result.message
    col = {n: i for i, n in enumerate(result.columns)}
    first_stand = run.stands[1] if len(run.stands) > 1 else math.inf
    rows = [row for row in result.rows if row[0] < first_stand]
    assert rows[-1][0] > 14.95  # past the see-saw
    spheres = [(row[0], row[col["flier.soft.contacts"]]) for row in rows if row[col["flier.soft.contacts"]] != 0]
    assert not spheres, spheres[:3]


def test_a_chatter_that_ends_in_a_cycles_held_entry_is_resolved_for_its_latest_sole():
    """Twelve contact changes within 1e-5 s whose latest entry is a settle cycle's "held" (which
    names no sole), planted on the humanoid standing on still ground: the chatter rule goes on
    for the latest change that names a sole, as for any chatter: its joint choice keeps both
    soles whole and sticking (the statics of standing), and nothing is handed off. Before, it
    looked up the sole named "" and raised a KeyError, which ended the 1.60 m woman's 10 minutes
    in beam seas at 440.39 s (issue 20's sweep)."""
    from flier_model.automaton import EventRecord
    from flier_model.contact import Character

    model = paper_humanoid()
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.0)
    sim = Simulator(model, obj, q, v, soft=SoftContact.of_model(model), friction=Friction())
    sole = model.soles[1].name
    for k in range(11):
        sim.events.append(EventRecord(1e-7 * k, "settle", sole, Character.FULL, Character.EDGE))
    sim.events.append(EventRecord(1.1e-6, "held", "", Character.NONE, Character.NONE))
    sim.automaton.stop_if_stuck()
    jointly = [e for e in sim.events if e.detail.get("jointly")]
    assert [(e.sole, e.after, e.detail["slipping"]) for e in jointly] == [
        (s.name, Character.FULL, False) for s in model.soles]
    assert not [e for e in sim.events if e.kind in ("compliant", "painleve")] and not sim.compliant
