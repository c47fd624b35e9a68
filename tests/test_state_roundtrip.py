"""FMU state round trips of Flier.fmu while a sole slides and while soft contact carries the soles.

test_fmu_state.py takes its state with the paper's no-slip soles; here the state is taken in the
two other contact modes, where the FMU state has more to carry: the slipping sole's slip direction
(Coulomb friction, friction.model = 1) and the compliant soles' sphere contacts (soft.soles = 1).
Both runs stand on the rolling, slippery deck of co_sim/cases/rolling_deck_slippery.toml (its
PlatformMotion signals recorded once and given to every run at the same communication points).
The oracle is the uninterrupted run; the criterion bit-identity (test_fmu_state.py says why), after
a detour with other inputs in the same instance, in a fresh instance, and in a fresh process.
"""
import json

import pytest
from test_fmu import Slave, same
from test_fmu_state import first_difference, run_child

from flier_model.models.paper_humanoid import STAND_POSTURE
from flier_model.ports import PLATFORM_SIGNALS

STEP = 0.01   # s, the case's communication step
AFTER = 20    # steps compared after the state is taken
DETOUR = 2    # steps of the detour
DECK = {"roll.amplitude": 0.25, "roll.period": 8.0}
STANDING = {"initial.height": 0.0, "support": 3, **{f"initial.q[{i}]": q for i, q in enumerate(STAND_POSTURE, 1)},
            **{f"q_ref[{i}]": q for i, q in enumerate(STAND_POSTURE, 1)},
            **{f"k[{i}]": 3000.0 if i <= 14 else 20.0 for i in range(1, 19)},
            **{f"b[{i}]": 60.0 if i <= 14 else 5.0 for i in range(1, 19)}}
CASES = {
    # the case file's stance and friction: the right sole slides on its edge from the start (measured:
    # 6 mm/s at 10 ms, 36 mm/s at 20 ms) and lifts off at 30 ms
    "slipping sole": ({**STANDING, "friction.model": 1, "friction.static": 0.2, "friction.kinetic": 0.15}, 0.01),
    # the same stance on compliant soles: spheres at the sole corners carry the body
    "soft soles": ({**STANDING, "soft.soles": 1, "soft.friction": 0.2}, 0.3),
}


def deck_signals(fmus, steps: int) -> list[dict]:
    """The PlatformMotion FMU's signals at the communication points k * STEP, k = 0 .. steps."""
    deck = Slave(fmus["PlatformMotion"], "deck").init(**DECK)
    out = [{n: deck.get(n) for n in PLATFORM_SIGNALS}]
    for _ in range(steps):
        deck.step(STEP)
        out.append({n: deck.get(n) for n in PLATFORM_SIGNALS})
    deck.close()
    return out


def step(s: Slave, k: int, deck: list[dict]) -> None:
    """Step k of the schedule: the deck's signals at k * STEP, then the step from there."""
    for name, x in deck[k].items():
        s.set(name, x)
    s.fmu.doStep(currentCommunicationPoint=k * STEP, communicationStepSize=STEP)


def continue_from(s: Slave, k0: int, deck: list[dict]) -> list[dict]:
    out = []
    for k in range(k0, k0 + AFTER):
        step(s, k, deck)
        out.append(s.outputs())
    return out


@pytest.fixture(scope="module", params=list(CASES))
def run(request, fmus):
    """(case, deck, k_save, outputs at the save, the uninterrupted continuation, the saved instance,
    its state, the serialised state)."""
    params, t_save = CASES[request.param]
    k_save = int(round(t_save / STEP))
    deck = deck_signals(fmus, k_save + AFTER + 1)
    ref = Slave(fmus["Flier"], "uninterrupted").init(**params)
    for k in range(k_save):
        step(ref, k, deck)
    at_save = ref.outputs()
    after = continue_from(ref, k_save, deck)
    ref.close()
    s = Slave(fmus["Flier"], "saved").init(**params)
    for k in range(k_save):
        step(s, k, deck)
    state = s.fmu.getFMUstate()
    assert same(s.outputs(), at_save)
    yield request.param, deck, k_save, at_save, after, s, state, s.fmu.serializeFMUstate(state)
    s.close()


def test_the_state_is_taken_in_the_contact_mode_it_is_meant_to_carry(run):
    case, _, _, at_save, after, *_ = run
    if case == "slipping sole":  # a sole slides when the state is taken and goes on sliding after it
        assert at_save["right_foot.slip"] == 1 and at_save["right_foot.slip_speed"] > 1e-3
        assert after[0]["right_foot.slip"] == 1 and after[0]["right_foot.slip_speed"] > at_save["right_foot.slip_speed"]
    else:  # the body stands on the soles' spheres, no rigid contact
        assert at_save["soft.contacts"] >= 4 and at_save["soft.penetration"] > 1e-4
        assert at_save["fallen"] == 0


@pytest.mark.slow
def test_restore_after_a_detour_continues_bit_identically(run):
    """Step on with other joint references, restore, continue: the uninterrupted run, bit for bit."""
    _, deck, k_save, at_save, after, s, state, _ = run
    s.set("q_ref[6]", s.get("q_ref[6]") + 0.3)
    s.set("q_ref[12]", s.get("q_ref[12]") - 0.2)
    for k in range(k_save, k_save + DETOUR):
        step(s, k, deck)
    assert not same(s.outputs(), after[DETOUR - 1])  # the detour went elsewhere
    s.fmu.setFMUstate(state)
    assert same(s.outputs(), at_save)
    assert first_difference(continue_from(s, k_save, deck), after) is None


def test_serialised_state_in_a_fresh_instance_continues_bit_identically(fmus, run):
    _, deck, k_save, at_save, after, _, _, blob = run
    f = Slave(fmus["Flier"], "fresh")
    f.fmu.setFMUstate(f.fmu.deSerializeFMUstate(blob))
    assert same(f.outputs(), at_save)
    assert first_difference(continue_from(f, k_save, deck), after) is None
    f.close()


def test_serialised_state_in_a_fresh_process_continues_bit_identically(fmus, tmp_path, run):
    """The bytes and the deck's signals through files into a Python process that has only the
    FMU's packed sources."""
    _, deck, k_save, at_save, after, _, _, blob = run
    (tmp_path / "state.bin").write_bytes(blob)
    (tmp_path / "deck.json").write_text(json.dumps(deck[k_save:k_save + AFTER]))
    result = run_child(fmus, tmp_path, f"""
fmu.setFMUstate(fmu.deSerializeFMUstate(open("state.bin", "rb").read()))
result = {{"restored": read(outputs), "after": []}}
for j, signals in enumerate(json.load(open("deck.json"))):
    fmu.setReal([var[n].valueReference for n in signals], list(signals.values()))
    fmu.doStep(currentCommunicationPoint=({k_save} + j) * {STEP!r}, communicationStepSize={STEP!r})
    result["after"].append(read(outputs))
""")
    assert same(result["restored"], at_save)
    assert first_difference(result["after"], after) is None


def test_a_state_taken_with_the_masters_tolerance_continues_with_it_in_a_fresh_instance(fmus):
    """fmi2SetupExperiment's tolerance is part of the state: a fresh instance (set up with the
    default) given the state of one that runs at tolerance 1e-6 continues that run, across the
    touch-down (0.145 s), bit for bit; the default tolerance would give another run."""
    def started(name: str, tolerance: float | None) -> Slave:
        s = Slave(fmus["Flier"], name)
        s.fmu.setupExperiment(tolerance=tolerance, startTime=0.0)
        s.fmu.enterInitializationMode()
        s.fmu.exitInitializationMode()
        return s

    def steps(s: Slave, k0: int, n: int) -> list[dict]:
        out = []
        for k in range(k0, k0 + n):
            s.fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
            out.append(s.outputs())
        return out

    loose = started("loose", 1e-6)
    steps(loose, 0, 100)
    blob = loose.fmu.serializeFMUstate(loose.fmu.getFMUstate())
    after = steps(loose, 100, 100)
    loose.close()
    default = started("default", None)
    steps(default, 0, 100)
    assert first_difference(steps(default, 100, 100), after) is not None  # the tolerance matters here
    fresh = Slave(fmus["Flier"], "fresh")
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))
    assert first_difference(steps(fresh, 100, 100), after) is None
    default.close()
    fresh.close()


def test_every_field_of_the_simulation_state_is_saved_and_restored():
    """Simulator.get_state carries every field the automaton evolves (SimulationState), and
    set_state gives them back in another simulator: a field added to the state and left out of the
    saved one (as the settles' memory of one instant could be) fails here."""
    from dataclasses import fields

    from flier_model.models import paper_humanoid
    from flier_model.objects import ContactObject
    from flier_model.simulator import Simulator, place_on_object

    model = paper_humanoid(q_reference=STAND_POSTURE)
    ground = ContactObject.ground()
    sim = Simulator(model, ground, *place_on_object(model, ground, height=0.0))
    sim.advance(0.05)
    configuration = ((frozenset({0, 1, 2, 3}), True), (frozenset({0, 1, 2, 3}), True))
    sim.state.settled = (sim.t, {configuration})   # as a settle at this instant leaves it
    sim.state.handed_off = ((1, 0.01),)             # as a hand-off to compliant contact leaves it
    saved = sim.get_state()
    names = [f.name for f in fields(type(sim.state))]
    assert set(names) <= set(saved), set(names) - set(saved)
    other = Simulator(model, ground, *place_on_object(model, ground, height=0.01))
    other.set_state(saved)
    for name in names:
        got, want = getattr(other.state, name), getattr(sim.state, name)
        if name == "settled":
            got, want = (got[0], frozenset(got[1])), (want[0], frozenset(want[1]))
        assert repr(got) == repr(want), name
