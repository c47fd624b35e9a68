"""The declared seams of the simulator (issue 17): a contact mode added in one module, the event
integrator chosen by name, the evaluation's source a field.

The viscous floor below is a contact mode written here, in the test, against
flier_model.contact_modes.ContactMode only: a rigid sole on it is free to slide (its tangential
rows freed, its normal and rotations kept) and the floor pulls on it with F = -c u, u the sole
centre's velocity along the floor. A box sliding on it keeps m du/dt = -c u, so its speed decays
as u0 exp(-c t / m) and it comes to rest u0 m / c further on: the oracle.
"""
import ast
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from flier_model.contact_modes import ContactMode, ForceInputs
from flier_model.models import rigid_box
from flier_model.objects import ContactObject
from flier_model.simulator import Settings, Simulator, place_on_object

MASS, C, U0 = 2.0, 3.0, 0.8  # kg, N s/m, m/s


class ViscousFloor(ContactMode):
    """Tangential force -c u on every rigid sole in contact; the sole slides freely otherwise."""

    TANGENTIAL = (0, 1)  # the x, y rows of a contact (object axes, contact.py)

    def __init__(self, damping: float):
        self.damping = damping

    def rows(self, contact, rows, i):
        kept = [k for k in range(len(rows.A)) if k not in self.TANGENTIAL]
        E = np.eye(len(rows.A))[:, kept]
        return replace(rows, J=rows.J[kept], A=rows.A[kept], s=rows.s[kept], s_dot=rows.s_dot[kept],
                       force_rows=rows.J[kept], expand=E, full=rows)

    def applied_force(self, inputs: ForceInputs):
        n = inputs.obj.R[:, 2]
        force = np.zeros(len(inputs.v))
        for c, fk in zip(inputs.contacts, inputs.feet):
            if c is not None:
                u = fk.J_center[:3] @ inputs.v  # world velocity of the sole centre (a still floor)
                force += fk.J_center[:3].T @ (-self.damping * (u - (u @ n) * n))
        return force

    def kernel_covers(self, contacts, walls) -> bool:
        return False  # the compiled kernel knows nothing of this force


def _sliding_box(mode: ContactMode | None, t_end: float, samples):
    box = rigid_box(length=0.4, width=0.3, height=0.2, mass=MASS)
    obj = ContactObject.ground()
    q, v = place_on_object(box, obj, height=0.0)
    v[:3] = (U0, 0.0, 0.0)  # body axes = world axes (unrotated)
    sim = Simulator(box, obj, q, v, modes=[mode] if mode is not None else [])
    out = []
    sim.advance(t_end, sample_times=samples, on_sample=lambda ev: out.append((ev.t, ev.q.copy(), ev.v.copy(), ev)))
    return sim, q, out


def test_a_viscous_floor_written_in_one_module_slows_a_sliding_box_as_exp_minus_c_t_over_m():
    samples = np.linspace(0.1, 1.5, 8)
    sim, q0, out = _sliding_box(ViscousFloor(C), 1.5, samples)
    assert sim.stopped is None and [e.kind for e in sim.events] == []  # it slides in FULL contact throughout
    for t, q, v, ev in out:
        assert ev.source == "reference"  # the kernel does not cover the mode: the reference evaluated
        decay = math.exp(-C * t / MASS)
        speed = pin.Quaternion(q[6], *q[3:6]).toRotationMatrix() @ v[:3]
        assert speed[0] == pytest.approx(U0 * decay, rel=1e-8)
        assert abs(speed[1]) < 1e-12 and abs(speed[2]) < 1e-9
        assert q[0] - q0[0] == pytest.approx(U0 * MASS / C * (1 - decay), rel=1e-8)
        # the floor's normal reaction carries the weight; the viscous force is the momentum rate
        assert ev.reactions[0].normal == pytest.approx(MASS * 9.81, rel=1e-9)


def test_without_the_mode_the_paper_contact_holds_the_box_where_it_lands():
    """The same start without the mode: the paper's no-slip contact projects the sliding
    velocity away at once (the mode above, not the simulator, made the box slide)."""
    sim, q0, out = _sliding_box(None, 0.2, [0.2])
    assert abs(sim.q[0] - q0[0]) < 1e-9 and np.max(np.abs(sim.v)) < 1e-9  # against 0.13 m with the mode


def test_a_second_event_integrator_is_chosen_by_name_without_touching_the_automaton(monkeypatch):
    """An integrator registered under a new name is the one Settings.integrator picks; this one
    is DOP853 itself, so the run is the default's bit for bit, and a name that is not registered
    is refused with the ones that are."""
    import flier_model.event_integrator as event_integrator
    from flier_model.scenarios import scenario

    made = []

    class Counting(event_integrator.DOP853Events):
        def step(self):
            made.append(self)
            super().step()

    monkeypatch.setitem(event_integrator.INTEGRATORS, "counting", Counting)
    runs = {}
    for name in ("dop853", "counting"):
        sim = scenario("paper-drop").simulator(Settings(integrator=name))
        sim.advance(0.2)
        runs[name] = sim
    assert made  # the named integrator took the steps
    a, b = runs["dop853"], runs["counting"]
    assert [(e.t, e.kind) for e in a.events] == [(e.t, e.kind) for e in b.events]
    assert np.array_equal(a.q, b.q) and np.array_equal(a.v, b.v)
    sim = scenario("paper-drop").simulator(Settings(integrator="rk4-by-hand"))
    with pytest.raises(ValueError, match="unknown integrator 'rk4-by-hand': give one of .*dop853"):
        sim.advance(0.01)


def test_no_class_of_the_library_exceeds_400_lines():
    """The simulator's seams stay seams: every class of flier_model/ fits in 400 lines."""
    root = Path(__file__).resolve().parent.parent / "flier_model"
    long = {}
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ClassDef) and node.end_lineno - node.lineno + 1 > 400:
                long[f"{path.relative_to(root)}:{node.name}"] = node.end_lineno - node.lineno + 1
    assert not long, long
    assert (root / "simulator.py").is_file()  # the walk saw the library
