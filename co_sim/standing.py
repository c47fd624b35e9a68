"""A person standing at a ship's deck point with Posture.fmu in the loop, re-stood after each
loss of balance: the MII runs of the humanoid and the human (co_sim/mii.py) by default.

Three FMUs through the master, Jacobi stepping as every case: ShipDeck -> Posture.fmu -> the
flier (Flier.fmu or the person's Human.fmu), the flier's outputs back into Posture.fmu. The
person stands in a stance people use at sea (flier_model/balance.py: the feet apart and turned out,
the mass centre midway over the soles fore and aft), the same posture as the flier's initial
joints, its PD references and the controller's nominal posture; the controller's gains are its
tested defaults scaled to the person by m g h, and it leans into the gravito-inertial vertical
(giv.gain 1).

Counted, each onset at its sample (the flier's exact event time where it gives one):
- `tip`: every touching sole was FULL and one leaves FULL contact (as for the statue);
- `slide`: no sole slipped and one does;
- `xcom`: the extrapolated centre of mass (Posture.fmu's `xcom.margin`, flier_model/balance.py)
  leaves the touching soles' convex hull: a step or a handhold would be needed;
- `fall`: the flier's `fallen` goes 1.
After each `xcom` onset and each fall the person is re-stood [choice: as the block is, and as
Graham's count assumes every interruption ends with the person standing]: the co-simulation
stops at that sample and a fresh one starts there (fresh FMU instances, the flier placed in
full contact on the deck, moving with it, at the deck's motion of that instant), and the count
goes on to the end of the exposure: the rates are per minute of sea. A fresh standing whose
XcoM is already outside the support at its first sample (a re-stand in the middle of the motion
that ended the last) is not a standing [choice: the person holds on]: nothing of it is counted
and the person is stood again at the next sample, until a standing starts inside (the note says
how often and how long). Before, such a standing was counted on with no onset to end it.
A step the flier refuses (its integration failed) ends that standing without an MII: the person
is stood again at its last sample [choice: the exposure goes on; `MiiRun.refused_at`, the sweep's
`refused_steps` and the note say where], unless the refusal is a standing's first step.
"""
from __future__ import annotations

from dataclasses import dataclass

import tomllib

from flier_model.contact import Character

CONTROLLERS = ("posture", "none")   # [person] controller: Posture.fmu in the loop, or the statue
POSTURE_FMU_NAME = "Posture.fmu"
XCOM = "posture.xcom.margin"
CRITERIA = {   # kind -> what it counts (the CSV's `criterion` column, the plot's legend)
    "tip": "a sole leaves FULL contact",
    "slide": "a sole starts to slip",
    "xcom": "the XcoM leaves the support polygon (Hof 2005)",
    "fall": "fallen (mass centre past the support)",
}


@dataclass(frozen=True)
class Stance:
    """The stance of a person: the gap between the inner sole edges (m) and each foot's toe-out (rad)."""

    width: float
    toe_out: float


def flier_model_of(case):
    """The kinematic model of the case's person (the paper humanoid or the human), for the stance."""
    from flier_model.models import paper_humanoid
    from flier_model.models.human import human_model
    if case.human is None:
        return paper_humanoid()
    zeros = (0.0,) * 18
    return human_model(case.human.stature, case.human.mass, case.human.sex, k=zeros, b=zeros)


def deck_tilt_at(ship_parameters: dict, t: float) -> tuple[float, float]:
    """(roll, pitch) of ShipDeck's deck with these parameters at time t (s), in the axes of a
    person facing the deck's x (Posture.fmu's heading axes; ShipDeck does not yaw)."""
    from flier_model.objects import rpy_to_matrix
    from flier_model.platforms import ShipDeck
    from flier_model.posture import deck_tilt

    ship = ShipDeck()
    for name, value in ship_parameters.items():
        if not ship.set(name, value):
            raise ValueError(ship.refusal)
    problems = ship.initialize(t)
    if problems:
        raise ValueError("; ".join(problems))
    s = ship.signals(t)
    return deck_tilt(rpy_to_matrix(s["platform.roll"], s["platform.pitch"], s["platform.yaw"])[:, 2])


def controlled_case(case, template: dict, flier_path: str, tilt: tuple[float, float] = (0.0, 0.0)) -> dict:
    """The master's case (a dict as a case file reads) of the controlled person: the ship case's
    template (ShipDeck and the flier) with the stance, and Posture.fmu connected. The person is
    placed in the stance aligned with gravity on a deck tilted by `tilt` (roll, pitch, rad: the
    deck's at the start; `posture.aligned_posture`), as the controller holds a standing person,
    so that a fresh start on a tilted deck is not the alignment's sudden motion."""
    from flier_model import balance, posture
    from flier_model.models.paper_humanoid import STAND_POSTURE

    from .mii import DEFAULT_FMU

    model = flier_model_of(case)
    stance = list(balance.stance_posture(model, STAND_POSTURE, width=case.stance.width, toe_out=case.stance.toe_out))
    ship_spec, flier_spec = template["fmu"]
    flier_spec["path"] = flier_path
    defaults = {name: start for name, _, _, start in posture.GAINS}
    gains = balance.scaled_gains(model, stance, defaults, posture.REFERENCE_MGH)
    parameters = {"q_nominal": stance, **gains, "giv.gain": 1.0, "tilt.tau": 0.5, **case.posture_parameters}
    if case.human is not None:
        parameters.update({"body.stature": case.human.stature, "body.mass": case.human.mass,
                           "body.sex": ("male", "female").index(case.human.sex)})
    placed = posture.aligned_posture(parameters, *tilt)
    # facing the deck's x axis: initial.yaw is the first sole's heading, turned out by the stance
    flier_spec["parameters"].update({"initial.q": placed, "q_ref": placed,
                                     "initial.yaw": -balance.soles_heading(model, placed)})
    posture_spec = {"name": "posture", "path": str(DEFAULT_FMU.parent / POSTURE_FMU_NAME), "parameters": parameters}
    # the controller reads the standing flier at initialisation
    template["fmu"] = [ship_spec, flier_spec, posture_spec]
    template["connection"] = [
        {"from": "ship", "to": "flier", "variables": "platform.*"},
        {"from": "ship", "to": "posture", "variables": "platform.*"},
        {"from": "flier", "to": "posture", "variables": "*"},
        {"from": "posture", "to": "flier", "variables": "*"},
    ]
    return template


def xcom_onsets(columns: list[str], rows: list[list]) -> list[float]:
    """Times of the samples where `xcom.margin` goes from >= 0 to < 0."""
    i = columns.index(XCOM)
    return [after[0] for before, after in zip(rows[:-1], rows[1:]) if before[i] >= 0.0 > after[i]]


class LossOfBalance:
    """run_case's stop_when: the first sample with `fallen` = 1 or an XcoM onset, or a first
    step that ends with the XcoM outside (its start, the initial row, is not shown to stop_when:
    either an onset within that step or a standing that started outside, `started_outside`)."""

    def __init__(self):
        self.margin = None

    def __call__(self, t: float, outputs: dict) -> bool:
        margin, before = outputs[XCOM], self.margin
        self.margin = margin
        return outputs["flier.fallen"] == 1 or ((before is None or before >= 0.0) and margin < 0.0)


def started_outside(columns: list[str], rows: list[list]) -> bool:
    """A standing whose XcoM is outside the support at its first sample: the deck's motion then
    is past what the stance holds (a re-stand in the middle of a large motion)."""
    return rows[0][columns.index(XCOM)] < 0.0


def simulate_controlled(case, *, progress: bool | None = None):
    """The controlled person's MII run over the whole exposure, re-stood after each XcoM onset
    and each fall (module docstring). Returns mii.MiiRun (its `stands`: the start times)."""
    from .humans import human_fmu
    from .master import CosimResult, run_case
    from .mii import HUMANOID_TEMPLATE, Mii, MiiRun, apply_numerics, count_from_outputs

    flier_path = str(case.fmu if case.human is None else human_fmu(case.human))
    miis, stands, held, refused, notes, columns, rows, events = [], [], [], [], [], None, [], []
    t, completed = 0.0, True
    while t < case.duration - 1e-9:
        template = tomllib.loads(HUMANOID_TEMPLATE.read_text())
        template["_file"] = str(HUMANOID_TEMPLATE)
        template["fmu"][0]["parameters"].update(case.ship_parameters)
        template["stop_time"], template["step"] = case.duration, case.step
        apply_numerics(case, template)
        stands.append(t)
        tilt = deck_tilt_at(template["fmu"][0]["parameters"], t)
        result = run_case(controlled_case(case, template, flier_path, tilt), start_time=t, progress=progress,
                          stop_when=LossOfBalance())
        columns, events = result.columns, events + result.events
        rows += result.rows if not rows else result.rows[1:] if result.rows[0][0] == rows[-1][0] else result.rows
        if started_outside(result.columns, result.rows) and result.stopped_at is not None:
            # not a standing: the person holds on through this sample and stands at the next
            stands.pop()
            held.append(result.stopped_at - t)
            t = result.stopped_at
            continue
        segment = count_from_outputs(result.columns, result.rows, prefix="flier.")
        miis += segment.miis
        miis += [Mii(x, "xcom", "support") for x in xcom_onsets(result.columns, result.rows)]
        if not result.completed:
            end = result.rows[-1][0]
            if end <= t + 1e-9:   # its first step refused: no sample to stand again from
                notes.append(result.message)
                completed = False
                break
            # the person's simulation cannot go on from here (e.g. a step that collapses on
            # corner impacts): stood again at the last sample, the refusal kept in the note
            refused.append(end)
            notes.append(f"re-stood after a refused step ({result.message})")
            t = end
            continue
        if result.stopped_at is None:
            break
        t = result.stopped_at
    miis.sort(key=lambda m: m.t)
    observed = rows[-1][0] if rows else 0.0
    restands = len(stands) - 1
    notes.insert(0, f"Posture.fmu in the loop; re-stood {restands} time{'s' if restands != 1 else ''}")
    if held:
        notes.insert(1, f"held on {len(held)} time{'s' if len(held) != 1 else ''} ({sum(held):.2f} s in all) "
                        "where a fresh standing's XcoM was outside the support")
    run = MiiRun(miis, observed, case.duration, "; ".join(notes), stands, refused_at=refused)
    run.cosim = CosimResult(columns or [], rows, sorted(events, key=lambda e: e[0]), completed, "; ".join(notes))
    return run


def full_at_start(columns: list[str], row: list, soles=("right_foot", "left_foot")) -> bool:
    """Every sole FULL in an output row (a re-stood person's first)."""
    return all(int(row[columns.index(f"flier.{s}.contact")]) == Character.FULL for s in soles)
