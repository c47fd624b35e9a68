"""Tipping coefficients measured: `flier tipping`. The deck's gravito-inertial force ratio is
ramped slowly (quasi-static) in one direction at a time, and the ratio is read where the first
sole leaves FULL contact and where the XcoM leaves the support polygon (flier_model/balance.py), for
the statue (the stiff posture hold in the ship case's feet-together stance, Posture.fmu an
observer with every gain 0: it writes the nominal references, so the flier is its own PD hold)
and for the controlled person (co_sim/standing.py: the stance at sea, Posture.fmu's scaled gains,
the gravito-inertial lean), side by side with Graham's l/h (0.25 sideways, 0.17 fore-aft).

The deck is driven from the master (run_case's before_step sets every platform input of the
flier and the controller at each communication point; no platform FMU): a force ratio
r(t) = rate (t - 2 tau + (t + 2 tau) exp(-t / tau)), smooth from rest (r, r', r'' 0 at t = 0), as
- a horizontal acceleration a = -r g along the direction (the person is pushed that way:
  `forward` is the deck accelerating aft), x(t) its integral;
- or a tilt theta(t) = atan(r(t)) about the deck's x (`roll`, port side up: pushed to
  starboard) or y (`pitch`, bow down: pushed forward), about the deck point under the soles.

The static prediction (the statue's oracle): a stiff body on fixed soles tips when the
gravito-inertial vertical through its mass centre reaches the support's edge, i.e. at the ratio
(distance of the mass centre to that edge) / (its height), both in deck axes, read from the
flier's `com.*` at the first sole's tip (`predicted`) and at the XcoM's exit (`xcom_predicted`),
the soles' corners at the start.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import tomllib

from flier_model import balance
from flier_model.objects import rpy_to_matrix
from flier_model.ports import PLATFORM_SIGNALS
from flier_model.spatial import GRAVITY

TAU = 0.5            # s: the ramp's smooth start
RATE = 0.05          # 1/s: the force ratio's rate (0.3 in about 6.5 s; the body's sway period is about 2 s)
MAX_RATIO = 0.4      # the ramp ends here
GRAHAM = {"forward": 0.17, "aft": 0.17, "port": 0.25, "starboard": 0.25, "roll": 0.25, "pitch": 0.17}
# direction -> (kind, deck axis index, sign of the push along it)
DIRECTIONS = {"forward": ("shift", 0, 1.0), "aft": ("shift", 0, -1.0), "port": ("shift", 1, 1.0),
              "starboard": ("shift", 1, -1.0), "roll": ("tilt", 0, -1.0), "pitch": ("tilt", 1, 1.0)}


def ratio(t: float, rate: float = RATE, tau: float = TAU) -> tuple[float, float, float]:
    """The force ratio r(t) = rate (t - 2 tau + (t + 2 tau) e^(-t/tau)) and its first two
    derivatives: r, r' and r'' are 0 at t = 0 (a tilt's angular acceleration starts from 0, as
    the acceleration of a shift does), r' tends to `rate`."""
    e = math.exp(-t / tau)
    return (rate * (t - 2.0 * tau + (t + 2.0 * tau) * e), rate * (1.0 - e * (1.0 + t / tau)),
            rate * t * e / (tau * tau))


def deck_signals(direction: str, t: float, rate: float = RATE) -> dict[str, float]:
    """The 18 platform signals (world axes) of the ramp in `direction` at t."""
    kind, axis, sign = DIRECTIONS[direction]
    out = dict.fromkeys(PLATFORM_SIGNALS, 0.0)
    r, dr, ddr = ratio(t, rate)
    if kind == "shift":
        tau, e = TAU, math.exp(-t / TAU)
        g = -sign * GRAVITY * rate   # a = g r / rate; v and x its integrals from rest
        name = "xy"[axis]
        out[f"platform.a{name}"] = g * (t - 2.0 * tau + (t + 2.0 * tau) * e)
        out[f"platform.v{name}"] = g * (t * t / 2 - 2.0 * tau * t + 3.0 * tau ** 2 - tau * (t + 3.0 * tau) * e)
        out[f"platform.{name}"] = g * (t ** 3 / 6 - tau * t * t + 3.0 * tau ** 2 * t + tau ** 2 * (t + 4.0 * tau) * e
                                       - 4.0 * tau ** 3)
        return out
    theta = math.atan(r)
    dtheta = dr / (1.0 + r * r)
    ddtheta = (ddr * (1.0 + r * r) - 2.0 * r * dr * dr) / (1.0 + r * r) ** 2
    # roll port up pushes to starboard (sign -1 along y); pitch bow down (about -y... see below)
    if axis == 0:   # roll about x, port (+y) up
        out["platform.roll"], out["platform.wx"], out["platform.alphax"] = theta, dtheta, ddtheta
    else:           # pitch about y with the bow (+x) down: a positive rotation about +y
        out["platform.pitch"], out["platform.wy"], out["platform.alphay"] = theta, dtheta, ddtheta
    return out


@dataclass
class RampResult:
    direction: str
    who: str
    sole_ratio: float       # at the first sole leaving FULL (nan: none within the ramp)
    xcom_ratio: float       # at the XcoM leaving the support (nan: none)
    slip_ratio: float       # at the first sole starting to slip (nan: none)
    predicted: float        # the static prediction at the sole's tip (nan without a tip)
    sole_time: float
    stopped: str
    wall: float = float("nan")   # s of wall time of the run
    xcom_predicted: float = float("nan")   # the static prediction at the XcoM's exit (nan without one)


def _corners(model, columns, row, platform) -> np.ndarray:
    """The soles' corners in deck axes from the flier's outputs in `row`."""
    def get(name):
        return row[columns.index(f"flier.{name}")]
    pm = model.pin_model
    R = rpy_to_matrix(get("base.roll"), get("base.pitch"), get("base.yaw"))
    p = np.array([get("base.x"), get("base.y"), get("base.z")])
    q = np.concatenate([p - R @ pm.inertias[1].lever, pin.Quaternion(R).coeffs(),
                        [get(f"q[{i}]") for i in range(1, model.n + 1)]])
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, q)
    return balance.sole_corners_in_deck(model, data, q, platform, range(len(model.soles)))


def static_prediction(direction: str, corners: np.ndarray, com_deck: np.ndarray) -> float:
    """(distance of the mass centre to the support's edge in the push direction) / (its height)."""
    kind, axis, sign = DIRECTIONS[direction]
    push = np.zeros(2)
    push[axis] = sign
    if kind == "tilt":   # roll port up pushes to starboard; pitch bow down pushes forward
        push = np.array([1.0, 0.0]) if axis == 1 else np.array([0.0, -1.0])
    edge = np.max(corners @ push)
    return float((edge - com_deck[:2] @ push) / com_deck[2])


def ramp(case_dict: dict, model, direction: str, who: str, *, rate: float = RATE, max_ratio: float = MAX_RATIO,
         progress=False) -> RampResult:
    """One ramp of the case (a master case dict with instances "flier" and "posture") up to the
    force ratio `max_ratio`."""
    from .master import run_case
    state = {"sole": None, "xcom": None, "slip": None}

    def drive(t, instances):
        signals = deck_signals(direction, t, rate)
        for inst in instances.values():
            for name, value in signals.items():
                if name in inst.variables and inst.variables[name].causality == "input":
                    inst.set(name, value)

    def stop(t, out):
        full = all(out[f"flier.{s.name}.contact"] == 1 for s in model.soles)
        if state["sole"] is None and not full:
            exact = out.get("flier.event.time", math.nan)
            state["sole"] = exact if t - case_dict["step"] < exact <= t else t
        if state["xcom"] is None and out["posture.xcom.margin"] < 0.0:
            state["xcom"] = t - case_dict["step"]   # the controller's output lags one step
        if state["slip"] is None and any(out[f"flier.{s.name}.slip"] == 1 for s in model.soles):
            state["slip"] = t
        # the statue's run ends once its first sole is off FULL and its XcoM out (fore and aft the XcoM
        # leaves first; sideways the unloaded sole rolls onto its inner edge at about half the ratio
        # the XcoM leaves at); the controlled one's at its XcoM's exit or its first slip (a `slide` MII;
        # what follows, a sole sliding on its edge, is slow to simulate and says nothing of the two
        # ratios before it)
        if who == "statue":
            done = state["sole"] is not None and state["xcom"] is not None
        else:
            done = state["xcom"] is not None or state["slip"] is not None
        return done or out["flier.fallen"] == 1

    stop_time = _time_of(max_ratio, rate)
    result = run_case(case_dict, stop_time=stop_time, before_step=drive, stop_when=stop, progress=progress)
    cols, rows = result.columns, result.rows
    corners = _corners(model, cols, rows[0], deck_signals(direction, 0.0, rate))

    def prediction_at(t):   # the static prediction from the mass centre at time t (nan: no such time)
        if t is None:
            return math.nan
        k = min(range(len(rows)), key=lambda i: abs(rows[i][0] - t))
        com = np.array([rows[k][cols.index(f"flier.com.{a}")] for a in "xyz"])
        vcom = np.array([rows[k][cols.index(f"flier.com.v{a}")] for a in "xyz"])
        r, _, _ = balance.deck_relative(com, vcom, deck_signals(direction, rows[k][0], rate))
        return static_prediction(direction, corners, r)

    def at(key):
        return ratio(state[key], rate)[0] if state[key] is not None else math.nan
    return RampResult(direction, who, at("sole"), at("xcom"), at("slip"), prediction_at(state["sole"]),
                      state["sole"] if state["sole"] is not None else math.nan, result.message,
                      xcom_predicted=prediction_at(state["xcom"]))


def _time_of(target: float, rate: float) -> float:
    from scipy.optimize import brentq
    return brentq(lambda t: ratio(t, rate)[0] - target, 0.0, 1e4)


def cases(person: dict, *, step: float = 0.01) -> dict[str, tuple[dict, object]]:
    """{"statue": (master case, model), "controlled": (...)} for a person given as an MII
    `[person]` table (humanoid or human)."""
    from .humans import human_fmu
    from .mii import HUMANOID_TEMPLATE, mii_case
    from .standing import controlled_case, flier_model_of
    table = {**person, "controller": "posture", "step": step}
    case = mii_case({"minutes": 1.0, "sea_state": 3, "heading_deg": 0.0, "person": table})
    flier = str(case.fmu if case.human is None else human_fmu(case.human))
    model = flier_model_of(case)
    out = {}
    for who in ("statue", "controlled"):
        template = tomllib.loads(HUMANOID_TEMPLATE.read_text())
        template["_file"] = str(HUMANOID_TEMPLATE)
        template["step"] = step
        master_case = controlled_case(case, template, flier)
        if who == "statue":   # the feet-together stand, Posture.fmu an observer: every gain 0, the flier's own PD hold
            from flier_model.models.paper_humanoid import STAND_POSTURE
            from flier_model.posture import GAINS
            stand = list(STAND_POSTURE)
            master_case["fmu"][1]["parameters"].update({"initial.q": stand, "q_ref": stand, "initial.yaw": 0.0})
            body = {k: v for k, v in master_case["fmu"][2]["parameters"].items() if k.startswith("body.")}
            master_case["fmu"][2]["parameters"] = {"q_nominal": stand, **{name: 0.0 for name, *_ in GAINS}, **body}
        master_case["fmu"] = master_case["fmu"][1:]   # no ShipDeck: the deck is driven by before_step
        master_case["connection"] = [c for c in master_case["connection"] if c["from"] != "ship"]
        out[who] = (master_case, model)
    return out


def run_tipping(person: dict, directions=tuple(DIRECTIONS), *, rate: float = RATE, step: float = 0.01,
                progress=False, who=("statue", "controlled"), max_ratio: float = MAX_RATIO) -> list[RampResult]:
    import time
    runs = cases(person, step=step)
    out = []
    for d in directions:
        for w in who:
            start = time.perf_counter()
            out.append(ramp(runs[w][0], runs[w][1], d, w, rate=rate, max_ratio=max_ratio, progress=progress))
            out[-1].wall = time.perf_counter() - start
    return out


COLUMNS = ("direction", "who", "sole_leaves_full_ratio", "xcom_leaves_support_ratio", "slip_ratio", "static_prediction",
           "static_prediction_at_xcom", "graham_l_over_h", "sole_time_s", "stopped", "wall_s")


def write_tipping(results: list[RampResult], out_dir) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "tipping.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in results:
            w.writerow([r.direction, r.who, f"{r.sole_ratio:.4f}", f"{r.xcom_ratio:.4f}", f"{r.slip_ratio:.4f}",
                        f"{r.predicted:.4f}", f"{r.xcom_predicted:.4f}",
                        GRAHAM[r.direction], f"{r.sole_time:.3f}", r.stopped, f"{r.wall:.0f}"])
    return path


def table_lines(results: list[RampResult]) -> list[str]:
    lines = [f"{'direction':10s} {'who':10s} {'sole off FULL':>13s} {'XcoM out':>9s} {'slip':>7s} {'static':>7s} "
             f"{'at XcoM':>7s} {'Graham':>7s} {'wall s':>7s}"]
    for r in results:
        lines.append(f"{r.direction:10s} {r.who:10s} {r.sole_ratio:13.4f} {r.xcom_ratio:9.4f} {r.slip_ratio:7.4f} "
                     f"{r.predicted:7.4f} {r.xcom_predicted:7.4f} {GRAHAM[r.direction]:7.2f} {r.wall:7.0f}")
    return lines
