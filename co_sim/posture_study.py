"""The posture controller's measurements: a push on a still deck and a slowly tilting deck, each
with Posture.fmu and with the stiff body alone (the same case without the controller).

    python -m co_sim.posture_study [--out results/posture]

prints the recovery time after the push and the tilt at which a sole first leaves full
contact, and writes figures (push.png, tilt.png) into --out. The cases are
co_sim/cases/posture_tilt.toml, and the same case on a still deck for the push; tests/test_posture.py
checks shorter runs of the same functions.
"""
from __future__ import annotations

import argparse
import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from co_sim.master import load_case, run_case

CASE = Path(__file__).resolve().parent / "cases" / "posture_tilt.toml"
ANKLE_PITCH = (7, 13)        # the paper humanoid's ankle pitch joints (right, left)
# The push [choice]: a pulse of ankle-pitch torque (both ankles, tipping the body backward, towards
# the heels: the CoP moves forward during the pulse, where the sole has room)
# PUSH_TORQUE x PUSH_DURATION = 8 N m s about the ankles, the angular impulse of a 10 N s
# horizontal push at the mass centre's height above the ankles (0.83 m), e.g. 100 N for 0.1 s.
# Flier.fmu has no external-force input; an ankle torque gives the body the same angular
# momentum about the ankles.
PUSH_TORQUE = 80.0          # N m, total over both ankles
PUSH_DURATION = 0.1         # s
PUSH_START = 0.1            # s
# Upright again: the mass centre back within this distance of the stance it held before the
# push (heading axes, horizontal), and its speed below UPRIGHT_SPEED, from then on.
UPRIGHT_DISTANCE = 0.002    # m
UPRIGHT_SPEED = 0.005       # m/s


@dataclass
class Run:
    t: np.ndarray
    columns: dict
    rows: np.ndarray
    message: str

    def __getitem__(self, name: str) -> np.ndarray:
        return self.rows[:, self.columns[name]]


def case(*, controller: bool, roll_ramp: float | None = None, pitch_ramp: float | None = None,
         gains: dict | None = None) -> dict:
    """The tilting-deck case (co_sim/cases/posture_tilt.toml), without the controller if
    `controller` is False (the stiff body), with other deck ramps (rad/s^2: roll, pitch) or
    controller parameters if given."""
    c = copy.deepcopy(load_case(CASE))
    if not controller:
        c["fmu"] = [f for f in c["fmu"] if f["name"] != "posture"]
        c["connection"] = [x for x in c["connection"] if "posture" not in (x["from"], x["to"])]
    for f in c["fmu"]:
        for axis, ramp in (("roll", roll_ramp), ("pitch", pitch_ramp)):
            if f["name"] == "deck" and ramp is not None:
                f["parameters"][f"{axis}.ramp"] = float(ramp)
        if f["name"] == "posture" and gains:
            f["parameters"].update({k: float(v) for k, v in gains.items()})
    return c


def run(c: dict, *, stop_time: float, push: bool = False, progress: bool | None = False,
        push_torque: float = PUSH_TORQUE, push_duration: float = PUSH_DURATION) -> Run:
    """Run a case through the master; with `push`, add the ankle torque pulse (PUSH_*, or
    `push_torque` N m for `push_duration` s) to the flier's tau_ff on top of what the controller
    (or the case) gives."""
    def pulse(t, instances):
        if PUSH_START - 1e-9 <= t < PUSH_START + push_duration - 1e-9:
            flier = instances["flier"]
            for j in ANKLE_PITCH:
                name = f"tau_ff[{j}]"
                base = instances["posture"].get([name])[0] if "posture" in instances else 0.0
                flier.set(name, base + push_torque / len(ANKLE_PITCH))   # positive: tips the body backward

    r = run_case(c, stop_time=stop_time, progress=progress, before_step=pulse if push else None)
    rows = np.array([[float(x) for x in row] for row in r.rows])
    return Run(rows[:, 0], {name: i for i, name in enumerate(r.columns)}, rows, r.message)


def first_partial_contact(r: Run, soles=("right_foot", "left_foot")) -> float:
    """The first output time at which a sole is not in full contact (inf: never). Also counts a
    change the flier's event log has inside a step (its `events` output grows): the time is
    then its `event.time`."""
    t = np.inf
    for s in soles:
        bad = np.nonzero(r[f"flier.{s}.contact"] != 1)[0]
        if bad.size:
            t = min(t, r.t[bad[0]])
    grew = np.nonzero(np.diff(r["flier.events"]) > 0)[0]
    if grew.size:
        t = min(t, r["flier.event.time"][grew[0] + 1])
    return float(t)


def recovery_time(r: Run, push_duration: float = PUSH_DURATION) -> float:
    """Time after the push's end from which the mass centre stays within UPRIGHT_DISTANCE of its
    position before the push and slower than UPRIGHT_SPEED (inf: not within the run)."""
    before = np.searchsorted(r.t, PUSH_START - 1e-9)
    com = np.stack([r["flier.com.x"], r["flier.com.y"]], axis=1)
    speed = np.hypot(r["flier.com.vx"], r["flier.com.vy"])
    ok = (np.linalg.norm(com - com[before], axis=1) < UPRIGHT_DISTANCE) & (speed < UPRIGHT_SPEED)
    bad = np.nonzero(~ok)[0]
    if bad.size == 0 or bad[-1] == len(ok) - 1:
        return np.inf
    return float(r.t[bad[-1] + 1] - (PUSH_START + push_duration))


def roll_of(r: Run) -> np.ndarray:
    return r["deck.platform.roll"]


def pitch_of(r: Run) -> np.ndarray:
    return r["deck.platform.pitch"]


PITCH_RAMP = -0.06   # rad/s^2: toes up, towards the heels, where the stance has the least room


def main(argv=None) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/posture")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pushes = {name: run(case(controller=ctrl, roll_ramp=0.0), stop_time=3.0, push=True, progress=None)
              for name, ctrl in (("stiff body", False), ("with Posture.fmu", True))}
    tilts = {name: run(case(controller=ctrl), stop_time=t_end, progress=None)
             for name, ctrl, t_end in (("stiff body", False, 2.0), ("with Posture.fmu", True, 4.5))}
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, r in pushes.items():
        before = np.searchsorted(r.t, PUSH_START - 1e-9)
        ax[0].plot(r.t, 1e3 * (r["flier.com.x"] - r["flier.com.x"][before]), label=name)
        ax[1].plot(r.t, r["flier.com.vx"], label=name)
    ax[0].axvspan(PUSH_START, PUSH_START + PUSH_DURATION, color="0.85", label="push")
    ax[0].set_ylabel("mass centre x - before push (mm)")
    ax[1].set_ylabel("mass centre vx (m/s)")
    ax[1].set_xlabel("t (s)")
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(out / "push.png", dpi=120)
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, r in tilts.items():
        ax[0].plot(roll_of(r), 1e3 * (r["flier.com.y"] - r["flier.com.y"][0]), label=name)
        t_leave = first_partial_contact(r)
        ax[1].plot(roll_of(r), r["flier.left_foot.contact"], label=f"{name}: left sole")
        if np.isfinite(t_leave):
            ax[0].axvline(np.interp(t_leave, r.t, roll_of(r)), ls=":", color="k")
    ax[0].set_ylabel("mass centre y - start (mm)")
    ax[1].set_ylabel("contact (1 full, 2 edge, 3 corner)")
    ax[1].set_xlabel("deck roll (rad)")
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(out / "tilt.png", dpi=120)
    print("push of", PUSH_TORQUE * PUSH_DURATION, "N m s about the ankles at", PUSH_START, "s:")
    for name, r in pushes.items():
        print(f"  {name}: upright again (mass centre within {UPRIGHT_DISTANCE * 1e3:g} mm, slower than "
              f"{UPRIGHT_SPEED * 1e3:g} mm/s) {recovery_time(r):.2f} s after the push; first partial contact at "
              f"t = {first_partial_contact(r):.3f} s")
    print("deck roll ramp", case(controller=False)["fmu"][0]["parameters"]["roll.ramp"], "rad/s^2:")
    for name, r in tilts.items():
        t_leave = first_partial_contact(r)
        roll = np.interp(t_leave, r.t, roll_of(r)) if np.isfinite(t_leave) else np.nan
        dy = r["flier.com.y"] - r["flier.com.y"][0]
        dy_leave = np.interp(t_leave, r.t, dy) if np.isfinite(t_leave) else np.nan
        print(f"  {name}: a sole first leaves full contact at t = {t_leave:.3f} s, deck roll {roll:.4f} rad, the mass "
              f"centre {1e3 * dy_leave:.1f} mm sideways from its start (run to {r.t[-1]:.1f} s, roll "
              f"{roll_of(r)[-1]:.3f} rad; largest sideways shift {1e3 * np.max(np.abs(dy)):.1f} mm)")
    print(f"deck pitch ramp {PITCH_RAMP} rad/s^2 (roll 0):")
    for name, ctrl, t_end in (("stiff body", False, 2.0), ("with Posture.fmu", True, 3.0)):
        r = run(case(controller=ctrl, roll_ramp=0.0, pitch_ramp=PITCH_RAMP), stop_time=t_end, progress=None)
        t_leave = first_partial_contact(r)
        pitch = np.interp(t_leave, r.t, pitch_of(r)) if np.isfinite(t_leave) else np.nan
        dx = r["flier.com.x"] - r["flier.com.x"][0]
        print(f"  {name}: a sole first leaves full contact at t = {t_leave:.3f} s, deck pitch {pitch:.4f} rad (run to "
              f"{r.t[-1]:.1f} s, pitch {pitch_of(r)[-1]:.3f} rad; largest fore-aft shift of the mass centre "
              f"{1e3 * np.max(np.abs(dx[:np.searchsorted(r.t, t_leave)])):.1f} mm before)")
    print(f"figures: {out / 'push.png'}, {out / 'tilt.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
