"""Posture.fmu's sagittal hip strategy against the ankle strategy alone: pushes about the ankles
(posture_study's pulse, 0.3 s long, of several torques) on a still deck.

    python -m co_sim.hip_study [--out results/posture] [--gain 4]

For each push and controller (`hip.gain` 0, the ankle strategy alone; `hip.gain` --gain, the
other hip parameters at their defaults) it measures how long the soles are off full contact,
the last time they are, the mass centre's largest excursion back and forward, whether the body
falls, and the time after the push from which it is upright again (posture_study.recovery_time),
in a 4 s run; writes hip.png (the 120 N m push: mass centre, contacts, hip torque) into --out,
then prints the table. tests/test_hip_strategy.py checks shorter runs of the same cases.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from co_sim import posture_study as study

PUSH_TORQUES = (80.0, 120.0, 140.0, 180.0)   # N m about the ankles, for 0.3 s
PUSH_DURATION = 0.3                          # s
STOP_TIME = 4.0                              # s


def not_full(r: study.Run) -> np.ndarray:
    """Per output time: a sole is not in full contact."""
    return (r["flier.right_foot.contact"] != 1) | (r["flier.left_foot.contact"] != 1)


def measure(r: study.Run) -> dict:
    off = not_full(r)
    before = np.searchsorted(r.t, study.PUSH_START - 1e-9)
    dx = r["flier.com.x"] - r["flier.com.x"][before]
    step = float(r.t[1] - r.t[0])
    return {"off": step * np.count_nonzero(off), "last": float(r.t[off][-1]) if off.any() else np.nan,
            "back": float(-dx.min()), "forward": float(dx.max()), "fallen": bool(np.any(r["flier.fallen"] != 0)),
            "upright": study.recovery_time(r, PUSH_DURATION)}


def run(torque: float, gain: float, stop_time: float = STOP_TIME) -> study.Run:
    return study.run(study.case(controller=True, roll_ramp=0.0, gains={"hip.gain": gain}), stop_time=stop_time,
                     push=True, push_torque=torque, push_duration=PUSH_DURATION)


def main(argv=None) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/posture")
    ap.add_argument("--gain", type=float, default=4.0, help="hip.gain of the hip strategy (default 4)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    controllers = {"ankle strategy alone": 0.0, f"with the hip strategy (hip.gain {args.gain:g})": args.gain}
    runs = {(T, name): run(T, gain) for T, (name, gain) in
            tqdm([(T, c) for T in PUSH_TORQUES for c in controllers.items()], desc="pushes")}
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for name in controllers:
        r = runs[(120.0, name)]
        before = np.searchsorted(r.t, study.PUSH_START - 1e-9)
        ax[0].plot(r.t, 1e3 * (r["flier.com.x"] - r["flier.com.x"][before]), label=name)
        ax[1].plot(r.t, not_full(r).astype(float), label=name)
        ax[2].plot(r.t, r["posture.hip.torque"], label=name)
    ax[0].axvspan(study.PUSH_START, study.PUSH_START + PUSH_DURATION, color="0.85", label="push, 120 N m")
    ax[0].set_ylabel("mass centre x - before push (mm)")
    ax[1].set_ylabel("a sole off full contact")
    ax[2].set_ylabel("hip strategy torque (N m)")
    ax[2].set_xlabel("t (s)")
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(out / "hip.png", dpi=120)
    print(f"pushes about the ankles for {PUSH_DURATION} s from t = {study.PUSH_START} s, still deck, "
          f"{STOP_TIME} s runs:")
    print("| push (N m) | controller | off full contact (s) | last off (s) | mass centre back / forward (mm) "
          "| fallen | upright after (s) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for (T, name), r in runs.items():
        m = measure(r)
        print(f"| {T:g} | {name} | {m['off']:.2f} | {m['last']:.2f} "
              f"| {1e3 * m['back']:.1f} / {1e3 * m['forward']:.1f} "
              f"| {'yes' if m['fallen'] else 'no'} | {m['upright']:.2f} |")
    print(f"figure: {out / 'hip.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
