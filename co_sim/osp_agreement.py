"""How closely libcosim reproduces the fmpy master on the exported cases: a figure, then a table.

    python -m co_sim.osp_agreement [--stop-time 0.5] [--out results/osp]

For heave and boat_two_way: the case exported (`co_sim.osp.export_osp`) and run in libcosim,
and run by the fmpy master with each of its initialisations ("ordered", its default, and
"rounds", libcosim's). Writes OUT/agreement.png (|libcosim - master| over time for the mass
centre height and the right sole's normal force) and prints the largest differences, with the
largest over every output relative to its unit's scale (`co_sim.osp.deviation`).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from co_sim.master import INITIALIZATIONS, load_case, run_case
from co_sim.osp import columns, deviation, export_osp, run_in_libcosim

CASES = Path(__file__).resolve().parent / "cases"
SIGNALS = (("flier.com.z", "m"), ("flier.right_foot.fz", "N"))
FLOOR = 1e-18  # drawn for an exact zero on the log axis


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=0.5, help="s, a whole number of 1 ms steps")
    parser.add_argument("--out", default="results/osp", help="folder of agreement.png and the exported cases")
    args = parser.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.out)
    names = ("heave", "boat_two_way")
    fig, axes = plt.subplots(len(names), len(SIGNALS), figsize=(11, 6.5), sharex=True, squeeze=False)
    table = []
    for row, name in enumerate(names):
        case = load_case(CASES / f"{name}.toml")
        start = time.perf_counter()
        osp = run_in_libcosim(export_osp(case, out_dir=out / name, stop_time=args.stop_time))
        walls = [f"{name}: wall time libcosim {time.perf_counter() - start:.1f} s (loading included)"]
        a = columns(osp)
        for scheme in INITIALIZATIONS:
            start = time.perf_counter()
            fmpy = run_case(case, stop_time=args.stop_time, initialization=scheme)
            walls.append(f"master ({scheme}) {time.perf_counter() - start:.1f} s")
            b = columns(fmpy)
            worst, where = deviation(osp, fmpy, case)
            table.append((name, scheme, *(float(np.max(np.abs(a[s] - b[s]))) for s, _ in SIGNALS), worst, where,
                          float(np.max(np.abs(a["t"] - b["t"])))))
            for col, (signal, unit) in enumerate(SIGNALS):
                ax = axes[row][col]
                ax.semilogy(a["t"], np.maximum(np.abs(a[signal] - b[signal]), FLOOR), label=f"master, {scheme}",
                            linestyle="-" if scheme == "ordered" else "--")  # both visible where they coincide
                ax.set_title(f"{name}: |libcosim - master| of {signal}", fontsize=9)
                ax.set_ylabel(unit)
        for ax in axes[row]:
            ax.legend(fontsize=8)
        print(", ".join(walls))
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "agreement.png", dpi=120)
    print(f"figure: {out / 'agreement.png'}")
    print(f"| case | master's initialisation | max abs diff {SIGNALS[0][0]} (m) | {SIGNALS[1][0]} (N) | "
          "largest over every output, relative to its unit's scale | communication times (s) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, scheme, dz, dfz, worst, where, dt in table:
        print(f"| {name} | {scheme} | {dz:.2g} | {dfz:.2g} | {worst:.2g} ({where}) | {dt:.2g} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
