"""Slipping soles in the compiled kernel (issue 18): wall time per simulated second of a sliding
segment with the kernel evaluating (and, where the object's motion is a hold, stepping) the
slipping contacts, against the rule before it (a slipping contact left to the Python reference
and scipy's steps: `NativeKernel.supports` refusing it), measured one after the other in one run
from the same state. A script, never a timed test; one run each (the machine is shared).

    python benchmarks/slip_kernel.py [--seconds S] [--fall]

ramp-library  test_friction_solve's ramp (the paper humanoid, every joint at zero, soft contact of
              the body, mu_s = mu_k = 0.03, the deck's fore-aft acceleration ramping at 0.1 m/s^3
              from t = 1 s; both soles slip at 3.94 s) in the library: advanced (by the kernel) to
              5 ms before the onset, then S seconds timed. The deck's cubic motion is not a
              second-order hold, so the kernel evaluates and scipy steps.
ramp-cosim    the same stance through CoSimFlier (Flier.fmu's core, its defaults: soft contact
              of every link) at 5 ms communication steps, the platform's position, velocity and
              acceleration set at each step (its second-order hold): from the first step after
              the onset, S seconds timed; here the kernel's C++ steps apply to the slide too.
fall          (--fall; about 10 minutes) tests/test_soft_contact.py's humanoid fall: the paper
              humanoid dropped 0.1034 m in its demonstration posture, friction at the soles and
              soft contact of every body part, 3.5 s until it lies at rest (its soles slide
              through much of it); wall time of the whole run, each way.
"""
from __future__ import annotations

import argparse
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flier_model.contact import Character  # noqa: E402
from flier_model.kernel import NativeKernel  # noqa: E402

JERK, MU, RAMP_START, H = 0.1, 0.03, 1.0, 0.005
T_SLIP = RAMP_START + MU * 9.81 / JERK


@contextmanager
def slipping_left_to_python():
    """The rule before: the kernel refuses a contact set with a slipping contact."""
    saved = NativeKernel.__dict__["supports"]
    NativeKernel.supports = staticmethod(lambda contacts: all(c is None or c.slip is None for c in contacts))
    try:
        yield
    finally:
        NativeKernel.supports = saved


def ramp_library():
    from flier_model.friction import Friction
    from flier_model.models import paper_humanoid
    from flier_model.objects import ContactObject, polynomial_motion
    from flier_model.simulator import Simulator, place_on_object
    from flier_model.soft_contact import SoftContact

    model = paper_humanoid(q_reference=np.zeros(18))
    k, b = np.full(18, 3000.0), np.full(18, 60.0)
    k[14:], b[14:] = 20.0, 5.0
    obj = ContactObject(polynomial_motion(jerk=(JERK, 0.0, 0.0), t0=RAMP_START))
    q, v = place_on_object(model, obj, t=RAMP_START)
    sim = Simulator(model, obj, q, v, t=RAMP_START, k=k, b=b, friction=Friction(MU, MU),
                    soft=SoftContact.of_model(model))
    sim.advance(T_SLIP - 0.005)
    return sim


def time_library(seconds: float, before: bool) -> tuple[float, str]:
    sim = ramp_library()
    t0 = sim.t
    with slipping_left_to_python() if before else _nothing():
        start = time.perf_counter()
        sim.advance(t0 + seconds)
        wall = time.perf_counter() - start
        source = sim.current().source
    assert all(c is not None and c.slip is not None for c in sim.contacts), "the soles do not slip"
    return wall / seconds, source


def ramp_cosim():
    from flier_model.cosim import CoSimFlier
    from flier_model.models import paper_humanoid

    flier = CoSimFlier(paper_humanoid())
    params = {"initial.height": 0.0, "support": 3, "friction.static": MU, "friction.kinetic": MU}
    for j in range(1, 19):
        params |= {f"initial.q[{j}]": 0.0, f"q_ref[{j}]": 0.0, f"k[{j}]": 3000.0 if j <= 14 else 20.0,
                   f"b[{j}]": 60.0 if j <= 14 else 5.0}
    for name, value in params.items():
        flier.set(name, value)
    assert not flier.initialize(0.0)
    return flier


def cosim_step(flier, t: float) -> None:
    tau = max(t - RAMP_START, 0.0)
    flier.set("platform.x", JERK * tau ** 3 / 6)
    flier.set("platform.vx", JERK * tau ** 2 / 2)
    flier.set("platform.ax", JERK * tau)
    assert not flier.step(t, H)


def time_cosim(seconds: float, before: bool) -> tuple[float, str]:
    flier = ramp_cosim()
    k = 0
    while not any(c is not None and c.slip is not None for c in flier.sim.contacts):
        cosim_step(flier, k * H)
        k += 1
    n = int(round(seconds / H))
    with slipping_left_to_python() if before else _nothing():
        start = time.perf_counter()
        for _ in range(n):
            cosim_step(flier, k * H)
            k += 1
        wall = time.perf_counter() - start
        source = flier.sim.current().source
    contacts = flier.sim.contacts
    assert all(c is not None and c.character == Character.FULL and c.slip is not None for c in contacts)
    return wall / (n * H), source


def time_fall(seconds: float, before: bool) -> tuple[float, str]:
    """Wall per simulated second of the whole 3.5 s fall (`seconds` unused)."""
    from flier_model.friction import Friction
    from flier_model.models import paper_humanoid
    from flier_model.models.paper_humanoid import DEMO_POSTURE
    from flier_model.objects import ContactObject
    from flier_model.simulator import Simulator, place_on_object
    from flier_model.soft_contact import SoftContact

    model = paper_humanoid(q_reference=np.array(DEMO_POSTURE))
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.1034)
    sim = Simulator(model, obj, q, v, soft=SoftContact.of_model(model), friction=Friction())
    with slipping_left_to_python() if before else _nothing():
        start = time.perf_counter()
        sim.advance(3.5)
        wall = time.perf_counter() - start
        slips = sum(e.kind == "slip" for e in sim.events)
    return wall / 3.5, f"{slips} slip events"


@contextmanager
def _nothing():
    yield


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=0.2, help="simulated seconds timed after the onset")
    parser.add_argument("--fall", action="store_true", help="also the humanoid fall (about 10 minutes)")
    args = parser.parse_args(argv)
    cases = [("ramp-library", time_library), ("ramp-cosim", time_cosim)] + ([("fall", time_fall)] if args.fall else [])
    for name, timer in cases:
        after, source_after = timer(args.seconds, before=False)
        before, source_before = timer(args.seconds, before=True)
        what = "the whole run" if name == "fall" else "while both soles slip"
        print(f"{name}: wall per simulated second, {what}: before {before:.2f} s ({source_before}), "
              f"after {after:.2f} s ({source_after}); gain {before / after:.1f}x", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
