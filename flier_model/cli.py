"""The `flier` command line.

    flier simulate paper-drop [--out DIR] [--t-end S] [--dt S]
"""
from __future__ import annotations

import argparse
import sys

from .scenarios import SCENARIOS, scenario


def _simulate(args) -> int:
    sc = scenario(args.scenario)
    result = sc.run(dt=args.dt, t_end=args.t_end, progress=not args.quiet or None)
    paths = result.write(args.out or f"results/{sc.name}")
    print(f"{sc.name}: {len(result.rows)} samples, {len(result.events)} events; stopped: {result.stop_reason}")
    for e in result.events:
        print("  " + e.describe())
    for imp in result.impacts[:1]:
        print(f"  first impact at t = {imp.t:.9f} s: total impulse (world) = "
              + ", ".join(f"{x:.4f}" for x in imp.impulse) + " N s")
    for name, path in paths.items():
        print(f"  {name}: {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="flier", description="Humanoid and human dynamics: flight, impact, contact.")
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run a named scenario and write CSV results")
    sim.add_argument("scenario", choices=sorted(SCENARIOS))
    sim.add_argument("--out", help="output directory (default results/NAME)")
    sim.add_argument("--t-end", type=float, default=None, help="end time, s (default: the scenario's)")
    sim.add_argument("--dt", type=float, default=1e-3, help="output sample interval, s (default 0.001)")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        if args.command == "simulate":
            return _simulate(args)
    except (ValueError, RuntimeError) as exc:
        print(f"flier: error: {exc}", file=sys.stderr)
        return 2
    return 1


if __name__ == "__main__":
    sys.exit(main())
