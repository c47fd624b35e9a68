"""Throughput of `flier sweep` on 2 Dask workers against serial (issue 11, item 4; a script,
never a timed test; target >= 1.8x).

    python benchmarks/sweep_throughput.py [--runs N] [--minutes M] [--workers W]

The same grid (the rigid block at ShipDeck's default deck point in sea state 6, N headings
from 0 to 90 deg, M minutes each) runs twice: serially in this process (`run_point` on each)
and on a LocalCluster of W single-threaded worker processes. Each side first runs one point
untimed (imports, the compiled kernel's load), so both time the runs themselves; the cluster's
start is timed apart and printed. Throughput = runs per minute of wall time.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from co_sim.sweep import check_sweep, grid, run_point


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--minutes", type=float, default=0.5)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    headings = [90.0 * i / max(args.runs - 1, 1) for i in range(args.runs)]
    sweep = check_sweep({"minutes": args.minutes, "sea_states": [6], "headings_deg": headings, "seeds": [7],
                         "persons": ["block"], "workers": args.workers})
    points = grid(sweep)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"{len(points)} runs of {args.minutes} min of sea (rigid block, sea state 6)")
    run_point(points[0], sweep)  # warm-up
    start = time.perf_counter()
    serial = [run_point(p, sweep) for p in points]
    t_serial = time.perf_counter() - start

    from dask.distributed import Client, LocalCluster
    start = time.perf_counter()
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=":0")
    client = Client(cluster)
    t_start = time.perf_counter() - start
    try:
        client.gather(client.map(run_point, points[:args.workers], [sweep] * args.workers, pure=False))  # warm-up
        start = time.perf_counter()
        parallel = client.gather(client.map(run_point, points, [sweep] * len(points), pure=False))
        t_parallel = time.perf_counter() - start
    finally:
        client.close()
        cluster.close()
    same = all(a["simulated_tips_per_min"] == b["simulated_tips_per_min"] for a, b in zip(serial, parallel))
    print(f"serial:            {t_serial:7.1f} s wall, {60 * len(points) / t_serial:6.2f} runs/min")
    print(f"{args.workers} Dask workers:    {t_parallel:7.1f} s wall, {60 * len(points) / t_parallel:6.2f} runs/min "
          f"(cluster start {t_start:.1f} s, not counted)")
    print(f"speed-up: {t_serial / t_parallel:.2f}x (target >= 1.8x); results identical: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
