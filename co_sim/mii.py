"""Motion Induced Interruptions counted on a simulated person, next to Graham's estimator.

`flier mii CASE.toml` runs one ship case: a deck point of ShipDeck in a sea state and heading
for some minutes, a person standing there (`block`: the stiff rigid block of Graham's person,
simulated by the library; `humanoid`: Flier.fmu through the co-simulation master; `human`: a
person of given stature, mass and sex, Human.fmu built once for them by co_sim/humans.py and
run as the humanoid), and counts

- tipping MIIs: the onsets of losing full support, where every touching sole was FULL and one
  leaves FULL contact (onto an edge or a corner, or off the deck). For rigid soles that is
  also where the support polygon's CoP margin reaches zero: the CoP of the whole body lies on
  the hull of the soles only where each sole's CoP lies on that boundary, i.e. on its edge;
- sliding MIIs: the onsets of slipping, where no sole slipped and one starts to (`<sole>.slip`
  going 1);

with their times and per minute, next to Graham's tipping crossings (co_sim/operability.py)
of the same deck motion at the same point.

After a fall [choice]: the rigid block is re-stood (placed back in full contact, moving with
the deck) as soon as the deck lets it stand (its exact criterion back inside l/h), and the
count goes on: Graham's count assumes every interruption ends with the person standing again.
A block has fallen when its mass centre is past the edge it pivots on (seen along the deck
normal: beyond it gravity alone keeps it going). The humanoid and the human with Posture.fmu
in the loop (the default) are re-stood after each loss of balance and each fall
(co_sim/standing.py). The statue (`controller = "none"`) is not: its count stops at the first
`fallen` = 1 and the rates are per minute of the time it stood, which the run reports; the
co-simulation stops there too (run_case's stop_when), since the body lying on the deck is the
slowest part to simulate and counts nothing.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomllib

from flier_model.contact import Character
from flier_model.cosim import INTEGRATOR_CODES, TOLERANCE_RANGE
from flier_model.results import Progress
from flier_model.simulator import NO_CONSISTENT_CONTACT, Settings

from .humans import HumanPerson, human_fmu, human_person
from .operability import (
    SEA_STATES,
    Crossing,
    ShipDeckMotion,
    StandingBlock,
    block_crossings,
    block_ratios,
    graham_crossings,
    graham_ratios,
    operability_step,
    per_minute,
    sea_state,
    ship_deck,
)

EDGE_SIDES = {"front": "forward", "rear": "aft", "left": "port", "right": "starboard"}
SIDE_NAMES = tuple(EDGE_SIDES.values())
SIMULATION_RTOL = 1e-8  # [choice] the block's integration: its tip times move by < 1e-9 s from rtol 1e-10
PERSONS = ("block", "humanoid", "human")
FMU_PERSONS = ("humanoid", "human")   # simulated through the master (their FMU has an integrator)
HUMANOID_TEMPLATE = Path(__file__).resolve().parent / "cases" / "ship_sea_state_5.toml"
DEFAULT_FMU = HUMANOID_TEMPLATE.parent.parent.parent / "build" / "Flier.fmu"  # what `flier build` writes


@dataclass(frozen=True)
class Mii:
    """One interruption: time (s), kind (tip, slide, fall), and where (a side or a sole)."""

    t: float
    kind: str
    where: str


# s: MIIs closer than this are one episode [choice: under half the shortest modal period of the
# study's seas (5.0 s, sea state 3's range in operability.SEA_STATES; ShipDeck has no forward
# speed, so waves meet the deck at their own periods): one wave's rocking is one episode]
EPISODE_GAP = 2.0


@dataclass
class MiiRun:
    """The simulated MIIs of one run and the time they were counted over."""

    miis: list[Mii]
    observed: float             # s the counts are over (the humanoid's: until its fall; the block's: the whole run)
    duration: float             # s asked for
    note: str = ""
    stands: list[float] = field(default_factory=list)  # s: when the block was stood up (first, then after falls)
    cosim: object = None        # the humanoid's: the master's CosimResult (every FMU output, the event table)
    stopped_at: float | None = None  # s: where the simulation was ended early, at the fall (None: ran to the end)
    refused_at: list[float] = field(default_factory=list)  # s: the controlled person's refused steps (re-stood there)

    def count(self, kind: str) -> int:
        return sum(1 for m in self.miis if m.kind == kind)

    def rate(self, kind: str) -> float:
        return per_minute(self.count(kind), self.observed)

    def episodes(self, gap: float | None = None) -> list[list[Mii]]:
        """The MIIs of every kind grouped into episodes: one starts at an MII more than `gap`
        (EPISODE_GAP) after the last one before it. A wave that rocks a person counts one
        episode however many onsets it has: the count a crew would report, and the one that is
        robust to the trajectory's smallest changes (docs/operability-people.md)."""
        gap = EPISODE_GAP if gap is None else gap
        groups: list[list[Mii]] = []
        for m in sorted(self.miis, key=lambda m: m.t):
            if groups and m.t - groups[-1][-1].t <= gap:
                groups[-1].append(m)
            else:
                groups.append([m])
        return groups

    def episode_rate(self) -> float:
        return per_minute(len(self.episodes()), self.observed)


# -- the counter from a flier's outputs ------------------------------------------------------

def count_from_outputs(columns: list[str], rows: list[list], *, prefix: str = "", soles=("right_foot", "left_foot")
                       ) -> MiiRun:
    """MIIs from a flier's sampled outputs (Flier.fmu's, through the master: `columns` names
    them as `prefix + variable`): tipping onsets where every sole was FULL and one leaves it
    (onto an edge, a corner or off the deck), sliding onsets where no sole slipped and one does, at the flier's exact
    event time when it reports one inside the step (`event.time`), else at the sample. The count
    stops at the first sample with `fallen` = 1."""
    index = {name: i for i, name in enumerate(columns)}
    need = [f"{prefix}{s}.{k}" for s in soles for k in ("contact", "slip")]
    missing = [n for n in need if n not in index]
    if missing:
        raise ValueError(f"the outputs have no {', '.join(missing)}: count_from_outputs needs each sole's contact "
                         "and slip (Flier.fmu's outputs)")
    contact = [index[f"{prefix}{s}.contact"] for s in soles]
    slip = [index[f"{prefix}{s}.slip"] for s in soles]
    fallen = index.get(prefix + "fallen")
    clock = index.get(prefix + "event.time")

    def full(row):
        return all(int(row[i]) == Character.FULL for i in contact)

    def slipping(row):
        return any(int(row[i]) == 1 for i in slip)

    miis, observed, note = [], rows[-1][0] - rows[0][0], ""
    for before, after in zip(rows[:-1], rows[1:]):
        t = after[0]
        if clock is not None and before[0] < after[clock] <= after[0]:
            t = after[clock]
        if full(before) and not full(after):
            left = [(s, int(after[i])) for s, i in zip(soles, contact) if int(after[i]) != Character.FULL]
            miis.append(Mii(t, "tip", "+".join(f"{s} {Character(c).name}" for s, c in left)))
        if not slipping(before) and slipping(after):
            miis.append(Mii(t, "slide", "+".join(s for s, i in zip(soles, slip) if int(after[i]) == 1)))
        if fallen is not None and int(after[fallen]) == 1:
            miis.append(Mii(after[0], "fall", "body"))
            observed = after[0] - rows[0][0]
            note = f"fell at t = {after[0]:.2f} s: counted over the {observed:.1f} s it stood"
            break
    return MiiRun(miis, observed, rows[-1][0] - rows[0][0], note)


# -- the rigid block, simulated --------------------------------------------------------------

def simulate_block(ship, block: StandingBlock, duration: float, *, progress: bool | None = None) -> MiiRun:
    """The rigid block (no joints, no controller, no-slip sole) standing on ShipDeck's deck
    point for `duration` s, simulated by the library on the exact deck motion
    (`ShipDeckMotion`); re-stood after each fall (module docstring)."""
    from flier_model.models import rigid_box
    from flier_model.objects import ContactObject
    from flier_model.simulator import Settings, Simulator, place_on_object

    box = rigid_box(length=2 * block.half_length, width=2 * block.half_width, height=2 * block.height,
                    mass=block.mass)
    obj = ContactObject(ShipDeckMotion(ship))
    settings = Settings(rtol=SIMULATION_RTOL, atol=SIMULATION_RTOL / 10)
    lx, ly = block.half_length, block.half_width

    def past_the_edge(ev):  # > 0 while the mass centre is over the sole's place on the deck
        g = ev.obj.to_object(ev.q[:3])
        return min(lx - abs(g[0]), ly - abs(g[1]))

    bar = Progress(duration, label="block", enabled=progress)
    miis, stands, note = [], [], ""
    step = operability_step(ship)
    t = _can_stand(ship, block, 0.0, duration, step)
    while t < duration:
        stands.append(t)
        q, v = place_on_object(box, obj, height=0.0, t=t)
        sim = Simulator(box, obj, q, v, t=t, settings=settings)
        ticks = np.arange(math.floor(t) + 1.0, duration, 1.0)
        sim.advance(duration, stop=past_the_edge, sample_times=ticks, on_sample=lambda ev: bar.update(ev.t))
        for e in sim.events:
            if e.before == Character.FULL and e.after != Character.FULL:
                where = e.detail.get("edge") or e.detail.get("corner") or e.after.name
                miis.append(Mii(e.t, "tip", EDGE_SIDES.get(where, where)))
        if sim.t >= duration:
            break
        if sim.stopped is not None and sim.stopped.reason == NO_CONSISTENT_CONTACT:
            note += f" the simulation stopped at {sim.t:.3f} s ({sim.stopped.message}); re-stood;"
        else:
            miis.append(Mii(sim.t, "fall", "body"))
        # a run that stopped where it began would stop there again: stand it a step later
        t = _can_stand(ship, block, sim.t if sim.t > t else t + step, duration, step)
        bar.update(t)
    bar.close()
    return MiiRun(miis, duration, duration, note.strip(), stands)


def _can_stand(ship, block: StandingBlock, t: float, duration: float, step: float) -> float:
    """The first time from t on (s) at which the block's exact criterion is inside l/h on both
    axes, to the sampling step (a block stood up beyond it would tip at once)."""
    limits = block.thresholds
    while t < duration:
        grid = t + step * np.arange(0, 200)
        r = block_ratios(ship, grid, block)
        inside = (np.abs(r["lateral"]) < limits["lateral"]) & (np.abs(r["longitudinal"]) < limits["longitudinal"])
        ok = np.nonzero(inside)[0]
        if ok.size:
            return float(grid[ok[0]])
        t = float(grid[-1]) + step
    return duration


# -- cases -----------------------------------------------------------------------------------

CASE_KEYS = {"description": str, "minutes": (int, float), "sea_state": int, "Hs": (int, float),
             "Tp": (int, float), "heading_deg": (int, float), "seed": int, "deck": dict, "ship": dict,
             "person": dict}
DECK_KEYS = ("x", "y", "z")
PERSON_KEYS = {"model": str, "height": (int, float), "half_width": (int, float), "half_length": (int, float),
               "mass": (int, float), "fmu": str, "step": (int, float), "stature": (int, float), "sex": str,
               "tolerance": (int, float), "integrator": str, "platform_hold": int, "controller": str,
               "stance_width": (int, float),
               "toe_out_deg": (int, float), "posture": dict}
CONTROL_KEYS = ("controller", "stance_width", "toe_out_deg", "posture")   # the humanoid's and the human's (standing.py)
BLOCK_KEYS = ("height", "half_width", "half_length", "mass")


@dataclass
class MiiCase:
    """A checked ship case: ShipDeck's parameters, the duration and the person."""

    name: str
    description: str
    duration: float
    ship_parameters: dict
    person: str
    block: StandingBlock
    fmu: Path | None            # the humanoid's; the human's is found (built) when it runs
    step: float
    human: HumanPerson | None = None
    tolerance: float | None = None  # the FMU's relative tolerance (fmi2SetupExperiment); None: its default
    integrator: str | None = None   # the FMU's parameter `integrator` by name; None: its default
    platform_hold: int | None = None  # the FMU's parameter `platform.hold` (2 or 3); None: its default
    # "posture": Posture.fmu in the loop, re-stood (co_sim/standing.py); "none": the statue
    controller: str = "none"
    stance: object = None           # standing.Stance of the controlled person
    # [person.posture]: Posture.fmu parameters over the scaled ones
    posture_parameters: dict = field(default_factory=dict)

    @property
    def person_label(self) -> str:
        """The person as tables and plots name it: block, humanoid, or the human's parameters."""
        return self.human.label if self.human is not None else self.person


def read_toml(path, what: str) -> dict:
    """The table of a TOML file; ValueError naming the file and what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} file {str(path)!r} does not exist")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None


def load_mii_case(path) -> MiiCase:
    """Read and check an MII case file (TOML); ValueError `file: what is wrong; the fix`."""
    path = Path(path)
    from .master import _Text
    return mii_case(read_toml(path, "case"), name=path.stem, where=str(path), folder=path.parent,
                    text=_Text(path, path.read_text()))


def mii_case(data: dict, *, name: str = "case", where: str = "case", folder: Path = Path("."), text=None) -> MiiCase:
    """Check an MII case given as a dict (what a case file reads); `text` (master._Text of the
    file) puts the line of a bad key into its message."""
    def fail(message, key=None, table="person"):
        if text is not None and key is not None:
            return ValueError(str(text.error(message, key, ("table " + table, 0))))
        return ValueError(f"{where}: {message}")

    def check_types(table: dict, allowed: dict, label: str):
        for key, value in table.items():
            if key not in allowed:
                raise fail(f"unknown key {label}{key!r}; allowed: {', '.join(allowed)}")
            if not isinstance(value, allowed[key]) or isinstance(value, bool):
                kinds = allowed[key] if isinstance(allowed[key], tuple) else (allowed[key],)
                raise fail(f"{label}{key} = {value!r} must be {' or '.join(k.__name__ for k in kinds)}")
            if isinstance(value, float) and not math.isfinite(value):
                raise fail(f"{label}{key} = {value} must be finite")

    check_types(data, CASE_KEYS, "")
    if "minutes" not in data:
        raise fail("minutes (of sea, > 0) is required, e.g. minutes = 10")
    if not data["minutes"] > 0:
        raise fail(f"minutes = {data['minutes']!r} is out of range: give the minutes of sea, > 0, e.g. minutes = 10")
    if "heading_deg" not in data:
        raise fail("heading_deg is required (degrees: 0 head seas, 90 beam seas, 180 following seas)")
    if "sea_state" in data:
        if "Hs" in data or "Tp" in data:
            raise fail("give sea_state or Hs and Tp, not both")
        try:
            st = sea_state(data["sea_state"])
        except ValueError as exc:
            raise fail(str(exc)) from None
        hs, tp = st.hs, st.tp
    elif "Hs" in data and "Tp" in data:
        hs, tp = float(data["Hs"]), float(data["Tp"])
    else:
        raise fail(f"give sea_state (one of {sorted(SEA_STATES)}) or both Hs (m) and Tp (s)")
    deck = data.get("deck", {})
    check_types(deck, {k: (int, float) for k in DECK_KEYS}, "deck.")
    ship = data.get("ship", {})
    for key in ship:
        if key in ("Hs", "Tp", "heading", "seed") or key.startswith("deck."):
            raise fail(f"ship.{key} is set by the case's own keys (sea_state or Hs/Tp, heading_deg, seed, [deck])")
    params = {**ship, "Hs": hs, "Tp": tp, "heading": math.radians(data["heading_deg"]),
              "seed": data.get("seed", 1), **{f"deck.{k}": v for k, v in deck.items()}}
    try:
        ship_deck(params)
    except ValueError as exc:
        raise fail(f"{exc}") from None
    person = data.get("person", {})
    check_types(person, PERSON_KEYS, "person.")
    model = person.get("model", "block")
    if model not in PERSONS:
        raise fail(f"person.model = {model!r}: choose one of {', '.join(PERSONS)}")
    human = None
    if model == "human":
        other = [k for k in person if k not in ("model", "step", "tolerance", "integrator", "platform_hold", "stature",
                                                "mass", "sex", *CONTROL_KEYS)]
        if other:
            raise fail(f"person.{other[0]} is not a key of the human (its keys: stature, mass, sex, step, tolerance, "
                       "integrator, platform_hold; "
                       "height, half_width, half_length are the block's)")
        try:
            human = human_person(person)
        except ValueError as exc:
            raise fail(str(exc)) from None
    elif "stature" in person or "sex" in person:
        raise fail(f"person.stature and person.sex are the human's: set person.model = \"human\" (model is {model!r})")
    geometry = {k: float(person[k]) for k in BLOCK_KEYS if k in person and model != "human"}
    try:
        block = StandingBlock(**geometry)
    except ValueError as exc:
        raise fail(str(exc)) from None
    fmu = None
    if model == "humanoid":
        if geometry:
            raise fail(f"person.{next(iter(geometry))} is the block's; the humanoid is Flier.fmu's paper humanoid")
        fmu = Path(person.get("fmu", DEFAULT_FMU))
        tried = [folder / fmu, Path.cwd() / fmu] if not fmu.is_absolute() else [fmu]
        found = [p for p in tried if p.is_file()]
        if not found:
            raise fail(f"person.fmu: no file at {', '.join(str(p) for p in tried)} (build it: flier build)")
        fmu = found[0].resolve()
    step = float(person.get("step", 0.01))
    if not step > 0:
        raise fail(f"person.step = {step} must be > 0 s")
    tolerance = person.get("tolerance")
    if tolerance is not None:
        lo, hi = TOLERANCE_RANGE
        if model not in FMU_PERSONS:
            raise fail(f"person.tolerance is the FMU's integrator tolerance (humanoid, human); the {model} is "
                       "simulated by the library at its own")
        if not lo <= tolerance <= hi:
            raise fail(f"person.tolerance = {tolerance:g} is outside [{lo:g}, {hi:g}]; e.g. tolerance = 1e-6 "
                       f"(the FMU's default is {Settings.rtol:g})")
        tolerance = float(tolerance)
    integrator = person.get("integrator")
    if integrator is not None:
        if model not in FMU_PERSONS:
            raise fail(f"person.integrator is the FMU's integrator (humanoid, human); the {model} is simulated by the "
                       "library")
        if integrator not in INTEGRATOR_CODES:
            raise fail(f"person.integrator = {integrator!r}: choose one of {', '.join(map(repr, INTEGRATOR_CODES))} "
                       f"(the FMU's default is {Settings.integrator!r}; docs/integrators.md)")
    platform_hold = person.get("platform_hold")
    if platform_hold is not None:
        if model not in FMU_PERSONS:
            raise fail(f"person.platform_hold is the FMU's platform hold (humanoid, human); the {model} is "
                       "simulated by the library")
        if platform_hold not in (2, 3):
            raise fail(f"person.platform_hold = {platform_hold!r}: give 2 (the second-order hold, the FMU's "
                       "default) or 3 (third order; docs/fmus.md)")
    controller, stance, posture_parameters = _control(person, model, fmu, fail)
    return MiiCase(name, data.get("description", ""), 60.0 * float(data["minutes"]), params, model, block, fmu, step,
                   human, tolerance, integrator, platform_hold, controller, stance, posture_parameters)


def apply_numerics(case: MiiCase, template: dict) -> None:
    """The case's integrator tolerance and choice and the platform's hold into a ship-case
    template (HUMANOID_TEMPLATE: its second FMU the flier)."""
    if case.tolerance is not None:
        template["tolerance"] = case.tolerance
    parameters = template["fmu"][1].setdefault("parameters", {})
    if case.integrator is not None:
        parameters["integrator"] = INTEGRATOR_CODES.index(case.integrator)
    if case.platform_hold is not None:
        parameters["platform.hold"] = case.platform_hold


def _control(person: dict, model: str, fmu: Path | None, fail):
    """The [person] keys of the controlled person (co_sim/standing.py): controller, stance,
    Posture.fmu parameters; ValueError (file:line, the fix) for a controller the model does not fit."""
    import math as _math

    from flier_model.balance import STANCE_RANGES, STANCE_TOE_OUT, STANCE_WIDTH
    from flier_model.posture import PostureController

    from .standing import CONTROLLERS, Stance
    given = [k for k in CONTROL_KEYS if k in person]
    if model not in FMU_PERSONS:
        if given:
            raise fail(f"person.{given[0]} is the humanoid's and the human's: the {model} has no joints for "
                       "Posture.fmu to drive; remove it, or set person.model = \"humanoid\" or \"human\"", given[0])
        return "none", None, {}
    controller = person.get("controller", "posture")
    if controller not in CONTROLLERS:
        raise fail(f"person.controller = {controller!r}: choose \"posture\" (Posture.fmu in the loop, the default) or "
                   "\"none\" (the statue: the stiff posture hold alone)", "controller")
    if controller == "none":
        extra = [k for k in given if k != "controller"]
        if extra:
            raise fail(f"person.{extra[0]} belongs to the controlled person: remove it or set "
                       "person.controller = \"posture\"", extra[0])
        return "none", None, {}
    if fmu is not None:
        from fmpy import read_model_description
        names = {v.name for v in read_model_description(str(fmu)).modelVariables}
        needed = {f"q_ref[{i}]" for i in range(1, 19)} | {"right_foot.contact", "left_foot.contact"}
        if not needed <= names or "q_ref[19]" in names:
            raise fail(f"person.fmu {fmu.name}: Posture.fmu drives the paper humanoid's 18 joints and its soles "
                       "right_foot, left_foot, which this FMU does not have; give the paper humanoid's Flier.fmu, "
                       "or set person.controller = \"none\"", "fmu")
    width = float(person.get("stance_width", STANCE_WIDTH))
    toe_out = _math.radians(float(person.get("toe_out_deg", _math.degrees(STANCE_TOE_OUT))))
    for key, value, (lo, hi), unit, scale in (("stance_width", width, STANCE_RANGES["width"], "m", 1.0),
                                              ("toe_out_deg", toe_out, STANCE_RANGES["toe_out"], "deg",
                                               180.0 / _math.pi)):
        if not lo <= value <= hi:
            raise fail(f"person.{key} = {value * scale:g} {unit} is outside [{lo * scale:g}, {hi * scale:g}] {unit} "
                       f"(default {(STANCE_WIDTH if key == 'stance_width' else STANCE_TOE_OUT) * scale:g})", key)
    ports = PostureController().port
    parameters = {}
    for key, value in person.get("posture", {}).items():
        port = ports.get(key)
        if port is None or port.causality != "parameter" or key.startswith(("q_nominal", "body.")):
            tunable = sorted(n for n, p in ports.items() if p.causality == "parameter"
                             and not n.startswith(("q_nominal", "body.")))
            raise fail(f"person.posture.{key} is not a gain of Posture.fmu; its gains are {', '.join(tunable)}",
                       key, "person.posture")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not _math.isfinite(value):
            raise fail(f"person.posture.{key} = {value!r} must be a finite number ({port.unit or 'ratio'})", key,
                       "person.posture")
        if not port.min <= value <= port.max:
            raise fail(f"person.posture.{key} = {value!r} is outside {port.bounds_text()}: gains are >= 0 "
                       f"(default {port.start:g}, scaled to the person where it is a stiffness or damping)", key,
                       "person.posture")
        parameters[key] = float(value)
    return controller, Stance(width, toe_out), parameters


def simulate_humanoid(case: MiiCase, *, progress: bool | None = None, stop_at_fall: bool = True) -> MiiRun:
    """The paper humanoid (or the case's human, Human.fmu) standing at the deck point (its FMU
    and ShipDeck.fmu through the master, the ship case's posture, friction and stiffened gains,
    the human's too), counted from its outputs. With stop_at_fall the
    co-simulation ends at the first sample with `fallen` = 1, where the count ends anyway."""
    from .master import run_case
    template = tomllib.loads(HUMANOID_TEMPLATE.read_text())
    template["_file"] = str(HUMANOID_TEMPLATE)   # its relative paths, and its name in messages
    ship_spec, flier_spec = template["fmu"]
    ship_spec["parameters"].update(case.ship_parameters)
    flier_spec["path"] = str(case.fmu if case.human is None else human_fmu(case.human))
    template["stop_time"], template["step"] = case.duration, case.step
    apply_numerics(case, template)
    fell = (lambda t, outputs: outputs["flier.fallen"] == 1) if stop_at_fall else None
    result = run_case(template, progress=progress, stop_when=fell)
    run = count_from_outputs(result.columns, result.rows, prefix="flier.")
    run.cosim, run.duration, run.stopped_at = result, case.duration, result.stopped_at
    if result.stopped_at is not None:
        stop = f"the simulation stopped there ({result.stopped_at:.2f} of {case.duration:g} s)"
        run.note = "; ".join(filter(None, (run.note, stop)))
    if not result.completed:
        run.note = (run.note + " " + result.message).strip()
    return run


@dataclass
class MiiReport:
    """A case's simulated MIIs next to Graham's crossings and the block's exact crossings."""

    case: MiiCase
    simulated: MiiRun
    graham: list[Crossing]
    exact: list[Crossing]

    def table(self) -> list[dict]:
        from .standing import CRITERIA
        rows = [{"t": m.t, "source": f"simulated {self.case.person}", "kind": m.kind, "where": m.where,
                 "criterion": CRITERIA.get(m.kind, "")} for m in self.simulated.miis]
        rows += [{"t": c.t, "source": "graham", "kind": "tip", "where": c.side,
                  "criterion": "Graham's force ratio reaches l/h"} for c in self.graham]
        rows += [{"t": c.t, "source": "exact block criterion", "kind": "tip", "where": c.side,
                  "criterion": "the rigid block's exact CoP reaches its edge"} for c in self.exact]
        return sorted(rows, key=lambda r: r["t"])


def run_mii(case: MiiCase, *, progress: bool | None = None) -> MiiReport:
    """Simulate the case's person and evaluate Graham's estimator on the same deck motion."""
    ship = ship_deck(case.ship_parameters)
    # the block's geometry is Graham's person unless the case changes it (the humanoid: always)
    graham = graham_crossings(ship, case.duration, height=case.block.height, lateral=case.block.thresholds["lateral"],
                              longitudinal=case.block.thresholds["longitudinal"])
    exact = block_crossings(ship, case.duration, case.block)
    if case.person == "block":
        simulated = simulate_block(ship, case.block, case.duration, progress=progress)
    elif case.controller == "posture":
        from .standing import simulate_controlled
        simulated = simulate_controlled(case, progress=progress)
    else:
        simulated = simulate_humanoid(case, progress=progress)
    return MiiReport(case, simulated, graham, exact)


def write_report(report: MiiReport, out_dir) -> dict[str, Path]:
    """mii.csv (every MII: time, source, kind, side or sole) and mii.png (deck motion, the
    tipping ratios against l/h, the MII marks) into out_dir; for a person simulated through the
    master also its results.csv and events.csv (every FMU output, the contact events)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"plot": out / "mii.png", "table": out / "mii.csv"}
    _plot(report, paths["plot"])
    if report.simulated.cosim is not None:
        from .master import write_result
        paths.update(write_result(report.simulated.cosim, out))
    with open(paths["table"], "w", newline="") as fh:
        w = csv.DictWriter(fh, ["t", "source", "kind", "where", "criterion"])
        w.writeheader()
        for row in report.table():
            w.writerow({**row, "t": f"{row['t']:.9f}"})
    return paths


def _plot(report: MiiReport, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    case = report.case
    ship = ship_deck(case.ship_parameters)
    t = np.arange(0.0, case.duration, operability_step(ship) / 2)
    from .operability import deck_motion
    m = deck_motion(ship, t)
    g = graham_ratios(ship, t, height=case.block.height)
    ex = block_ratios(ship, t, case.block)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(11, 8))
    axes[0].plot(t, np.degrees(m.roll), label="roll (port up)")
    axes[0].plot(t, np.degrees(m.pitch), label="pitch (bow down)")
    axes[0].set_ylabel("deg")
    axes[0].legend(loc="upper right")
    axes[0].set_title(f"{case.name}: Hs {case.ship_parameters['Hs']} m, Tp {case.ship_parameters['Tp']} s, "
                      f"heading {math.degrees(case.ship_parameters['heading']):.0f} deg; person: {case.person_label}")
    for ax, axis in zip(axes[1:], ("lateral", "longitudinal")):
        c = case.block.thresholds[axis]
        ax.plot(t, g[axis], lw=0.8, label="Graham")
        ax.plot(t, ex[axis], lw=0.8, ls="--", label="exact, rigid block")
        for s in (c, -c):
            ax.axhline(s, color="k", lw=0.6)
        sides = ("port", "starboard") if axis == "lateral" else ("forward", "aft")
        marks = [mi for mi in report.simulated.miis if mi.kind == "tip" and mi.where in sides]  # the block's
        ax.plot([mi.t for mi in marks], [c if mi.where in ("starboard", "aft") else -c for mi in marks], "rv",
                label=f"simulated tip ({case.person})")
        soles = [mi.t for mi in report.simulated.miis if mi.kind == "tip" and mi.where not in SIDE_NAMES]
        if soles:  # the humanoid's onsets name a sole, not a side: marked on both axes
            ax.plot(soles, [0.0] * len(soles), "rv", mfc="none", label="simulated tip (a sole leaves FULL)")
        xcoms = [mi.t for mi in report.simulated.miis if mi.kind == "xcom"]
        if xcoms:
            ax.plot(xcoms, [0.0] * len(xcoms), "m^", mfc="none", label="XcoM leaves the support (re-stood)")
        falls = [mi.t for mi in report.simulated.miis if mi.kind == "fall"]
        slides = [mi.t for mi in report.simulated.miis if mi.kind == "slide"]
        ax.plot(falls, [0.0] * len(falls), "kx", label="fall")
        if slides:
            ax.plot(slides, [0.0] * len(slides), "g^", label="slide")
        ax.set_ylabel(f"{axis} force ratio")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary_lines(report: MiiReport) -> list[str]:
    """What `flier mii` prints: both counts side by side, then the times."""
    run, minutes = report.simulated, report.case.duration / 60.0
    lines = [f"{report.case.name}: {minutes:g} min, Hs {report.case.ship_parameters['Hs']} m, "
             f"Tp {report.case.ship_parameters['Tp']} s, heading "
             f"{math.degrees(report.case.ship_parameters['heading']):.0f} deg, person {report.case.person_label}",
             f"  {'':28s} {'count':>6s} {'per min':>8s}",
             f"  {'simulated tipping MIIs':28s} {run.count('tip'):6d} {run.rate('tip'):8.2f}",
             f"  {'simulated sliding MIIs':28s} {run.count('slide'):6d} {run.rate('slide'):8.2f}",
             f"  {'simulated falls':28s} {run.count('fall'):6d} {run.rate('fall'):8.2f}",
             *([f"  {'simulated XcoM MIIs':28s} {run.count('xcom'):6d} {run.rate('xcom'):8.2f}"]
               if report.case.controller == "posture" else []),
             f"  {'simulated MII episodes':28s} {len(run.episodes()):6d} {run.episode_rate():8.2f}",
             f"  {'Graham tipping MIIs':28s} {len(report.graham):6d} "
             f"{per_minute(len(report.graham), report.case.duration):8.2f}",
             f"  {'exact block criterion':28s} {len(report.exact):6d} "
             f"{per_minute(len(report.exact), report.case.duration):8.2f}"]
    if run.note:
        lines.append(f"  note: {run.note}")
    lines.append("  simulated: " + ", ".join(f"{m.kind} {m.where} {m.t:.3f} s" for m in run.miis))
    lines.append("  Graham:    " + ", ".join(f"{c.side} {c.t:.3f} s" for c in report.graham))
    return lines
