"""The support polygon is a polygon (issue 8, item 7).

The ZMP must lie inside the convex hull of the sole corners that touch the support; the hull is
computed here from Pinocchio's placements of the corner frames (scipy's ConvexHull), the ZMP
from Pinocchio's centroidal dynamics (rate of momentum with the solved accelerations), checked
against the project's multibody ZMP and its CoP. Cases: the Bioloid squat (double support),
standing in double support on still ground (the paper humanoid as the co-simulation cases
stand it, and the Bioloid), and the demonstration (paper-drop): inside the sole rectangle
during full-sole single support, on the sole's edge at the to-edge instant, and on that edge
while the foot rotates about it. (Double support on the moving platform:
tests/test_moving_platform.py.) Checked against a deliberate fault: with the FULL sole's CoP
margins 20% too wide (dynamics.sole_reaction), the ZMP leaves the sole by 8.9 mm during "full"
support and sits 10 mm beyond the edge at the to-edge instant: both paper-drop tests fail.
"""
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import ConvexHull

from flier_model.contact import Character
from flier_model.models import paper_humanoid
from flier_model.models.paper_humanoid import STAND_POSTURE
from flier_model.objects import ContactObject
from flier_model.scenarios import scenario
from flier_model.simulator import Simulator, place_on_object
from flier_model.zmp import cop, zmp

# Every ZMP here is the same point three ways (centroidal, multibody, reactions): they agree
# to round-off (~1e-15 m); 1e-9 m is the documented bound (method.md §4).
SAME_POINT = 1e-9


def touching_corners(model, data, q, kin, contacts) -> np.ndarray:
    """The touching corners (k x 2) in object coordinates on its surface, from Pinocchio."""
    pin.framesForwardKinematics(model.pin_model, data, q)
    pts = [kin.to_object(data.oMf[model.corner_frame_ids[i][k]].translation)
           for i, c in enumerate(contacts) if c is not None for k in sorted(c.corners)]
    return np.array(pts)[:, :2]


def centroidal_zmp(model, data, ev) -> np.ndarray:
    """ZMP from Pinocchio's centroidal momentum rate: the gravito-inertial force F = dh/dt - m g
    and its moment about the object origin n_O = dk_G/dt + (c - O) x F; the point of the
    surface where the moment has no tangential part."""
    pin.computeCentroidalMomentumTimeVariation(model.pin_model, data, ev.q, ev.v, ev.a)
    F = data.dhg.linear - model.total_mass * model.pin_model.gravity.linear
    n_O = data.dhg.angular + np.cross(data.com[0] - ev.obj.p, F)
    xO, yO, zO = ev.obj.R.T
    return np.array([-(yO @ n_O) / (zO @ F), (xO @ n_O) / (zO @ F)])


def hull_margin(points: np.ndarray, p: np.ndarray) -> float:
    """Signed distance of p inside the convex hull of the 2-D points (negative: outside)."""
    hull = ConvexHull(points)
    return float(-np.max(hull.equations[:, :2] @ p + hull.equations[:, 2]))


def segment_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    s = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return float(np.linalg.norm(a + s * (b - a) - p))


def _watch(sim, records, *, characters):
    """on_sample: the ZMP against the hull of the touching corners, at each sample (the
    corners of sim.contacts, the set that holds between the events around the sample)."""
    model = sim.model
    data = model.pin_model.createData()

    def check(ev):
        p = centroidal_zmp(model, data, ev)
        assert np.linalg.norm(p - zmp(model, data, ev)) < SAME_POINT
        assert np.linalg.norm(p - cop(ev)) < SAME_POINT
        assert [c.character if c is not None else Character.NONE for c in sim.contacts] == characters
        assert [r.character if r is not None else Character.NONE for r in ev.reactions] == characters
        pts = touching_corners(model, data, ev.q, ev.obj, sim.contacts)
        records.append((ev.t, hull_margin(pts, p)))

    return check


def _double_support(sim, t_end, n):
    records = []
    sim.advance(t_end, sample_times=np.linspace(t_end / n, t_end, n),
                on_sample=_watch(sim, records, characters=[Character.FULL, Character.FULL]))
    assert len(records) == n and not [e for e in sim.events if e.kind != "settle"]
    return records


def test_bioloid_squat_zmp_inside_the_hull_of_both_soles():
    sc = scenario("bioloid-squat")
    records = _double_support(sc.simulator(), sc.t_end, 20)
    # the squat's ZMP stays within about 10 mm of the sole centres (README): far inside
    assert min(m for _, m in records) > 0.02


def test_standing_on_still_ground_zmp_inside_the_hull():
    human = paper_humanoid(q_reference=STAND_POSTURE)
    ground = ContactObject.ground()
    q, v = place_on_object(human, ground, joints=np.array(STAND_POSTURE), height=0.0)
    k = [3000.0] * 14 + [20.0] * 4   # co_sim/cases/heave.toml
    b = [60.0] * 14 + [5.0] * 4
    records = _double_support(Simulator(human, ground, q, v, k=k, b=b), 0.2, 5)
    assert min(m for _, m in records) > 0.03
    sc = scenario("bioloid-stand")
    records = _double_support(sc.simulator(), 0.5, 5)
    assert min(m for _, m in records) > 0.01


@pytest.fixture(scope="module")
def paper_drop():
    """The demonstration to just past its to-edge event: the full-sole phase sampled every
    5 ms, the event instant itself and the first 50 ms of the rotation about the edge."""
    sc = scenario("paper-drop")
    sim = sc.simulator()
    model = sim.model
    data = model.pin_model.createData()
    right = model.sole_index["right_foot"]
    sim.advance(0.15)  # touch-down at 0.145 s (test_oracles)
    assert [c is not None and c.character for c in sim.contacts] == [Character.FULL, False]
    full = []
    watch = _watch(sim, full, characters=[Character.FULL, Character.NONE])
    saved = None
    for ts in 0.155 + 0.005 * np.arange(170):  # to 1.0 s at most: on until the to-edge event
        state = sim.get_state()
        sim.advance(ts, sample_times=[ts], on_sample=lambda ev: ev.reactions[right].character == Character.FULL
                    and watch(ev))
        if any(e.kind == "to-edge" for e in sim.events):
            saved = state
            break
    assert saved is not None, "no to-edge event by 1 s"
    edge_event = next(e for e in sim.events if e.kind == "to-edge")
    t_edge = edge_event.t
    after = sim.contacts[right]
    rotating = []

    def on_edge(ev):
        assert ev.reactions[right].character == Character.EDGE
        a, b = touching_corners(model, data, ev.q, ev.obj, sim.contacts)
        rotating.append(segment_distance(a, b, centroidal_zmp(model, data, ev)))

    sim.advance(ts + 0.05, sample_times=np.linspace(ts + 0.005, ts + 0.05, 10), on_sample=on_edge)
    # The state at the event instant: the same run again from the last sample before it
    # (set_state continues bit for bit) up to t_edge; the change to EDGE is continuous (no
    # impact), so q, v there are the event's, evaluated with the FULL contact that reached it.
    sim.set_state(saved)
    sim.advance(t_edge)
    assert sim.t == t_edge
    ev = sim.evaluate(t_edge, sim.q, sim.v, contacts=saved["contacts"])
    at_edge = [(ev.t, centroidal_zmp(model, data, ev), touching_corners(model, data, ev.q, ev.obj, saved["contacts"]),
                ev.reactions[right].margins)]
    return dict(full=full, t_edge=t_edge, detail=edge_event.detail, at_edge=at_edge, after=after,
                rotating=rotating, sole=model.soles[right])


def test_paper_drop_zmp_inside_the_sole_during_full_single_support(paper_drop):
    full = paper_drop["full"]
    # inside the rectangle of the 4 touching corners the whole phase (it comes within 12 mm of
    # the right edge at 0.25 s and ends on the left edge at 0.710 s, README); the last sample,
    # at 0.710 s, is 12 um before the event
    assert min(m for _, m in full) > -SAME_POINT
    assert max(m for _, m in full) < paper_drop["sole"].width / 2
    assert len(full) == 112  # 0.155 ... 0.710 s


def test_paper_drop_zmp_on_the_edge_at_the_to_edge_instant(paper_drop):
    (t, p, corners, margins), = paper_drop["at_edge"]
    assert t == paper_drop["t_edge"]
    # corners 0..3: front-left, front-right, rear-right, rear-left; edge k joins k and k+1
    distances = [segment_distance(corners[k], corners[(k + 1) % 4], p) for k in range(4)]
    # The event is located by root finding on the dense output to a few eps in t, the margin
    # there is ~1e-12 N m (round-off of the reactions), so the ZMP is on the edge to ~1e-13 m
    # (measured 8e-14 m); 1e-9 m bounds every round-off on the way.
    assert min(distances) < 1e-9
    assert hull_margin(corners, p) > -1e-9                    # and not beyond it
    assert int(np.argmin(distances)) == 3                     # the left edge, corners 3 and 0
    assert paper_drop["detail"]["edge"] == "left"
    assert paper_drop["after"].corners == frozenset({3, 0})   # the EDGE contact that follows
    assert int(np.argmin(margins)) == 3                       # the project's margin that fired
    assert paper_drop["t_edge"] == pytest.approx(0.710068615, abs=1e-6)  # README's event log


def test_paper_drop_zmp_stays_on_the_edge_while_the_foot_rotates(paper_drop):
    # In EDGE contact the only support is the edge: the ZMP (= CoP) lies on that segment
    # (the hull of its two corners), to round-off.
    assert len(paper_drop["rotating"]) == 10
    assert max(paper_drop["rotating"]) < 1e-9
