"""The `flier` command line.

    flier simulate paper-drop [--out DIR] [--t-end S] [--dt S]
    flier build [--dest DIR]                       all FMUs into build/
    flier build --urdf FILE --sole NAME:LINK[:LENGTH:WIDTH[:X,Y,Z]][:rpy=R,P,Y|:normal=AXIS] ...
                [--srdf FILE [--posture NAME]] [--height M] [--support N]
    flier build --human --height M --mass KG --sex male|female   build/Human.fmu, a person (de Leva 1996)
    flier build --platform FILE                    a pythonfmu slave script with this project's FMI layer
    flier cosim co_sim/cases/NAME.toml [--out DIR] [--stop-time S] [--initialization ordered|rounds] [--export-osp]
    flier mii CASE.toml [--out DIR] [--minutes M]    MIIs of a person at a deck point, next to Graham's
    flier sweep SWEEP.toml [--out DIR] [--serial] [--resume]   a grid of MII cases on Dask
    flier tipping [--person humanoid] [--directions forward,roll]   tipping coefficients on slow deck ramps
    flier export-urdf MODEL FILE
    flier verify [--out DIR]                       the Sec. 6 semi-inverse ZMP check
    flier plot RESULT [--out DIR]                  every figure of a result directory
    flier report RESULT [--out FILE]               one self-contained HTML page
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flier_model.scenarios import SCENARIOS, scenario


def _simulate(args) -> int:
    sc = scenario(args.scenario)
    result = sc.run(dt=args.dt, t_end=args.t_end, progress=False if args.quiet else None)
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


SOLE_SYNTAX = "NAME:LINK[:LENGTH:WIDTH[:X,Y,Z]][:rpy=R,P,Y | :normal=AXIS]"


def _parse_sole(text: str) -> dict:
    """NAME:LINK, then optionally LENGTH:WIDTH (m) and the centre X,Y,Z (m, link axes), and the
    sole frame's orientation in the link: rpy=R,P,Y (rad) or normal=AXIS (the link axis pointing
    out of the sole to the ground: +x, -x, +y, -y, +z, -z, or X,Y,Z). Keyed parts may also give
    length=, width=, center=. What is left out comes from the link's collision box."""
    parts = text.split(":")
    if len(parts) < 2 or not parts[0] or not parts[1]:
        raise ValueError(f"--sole {text!r}: expected {SOLE_SYNTAX}")
    sole: dict = {"name": parts[0], "link": parts[1]}
    positional = ["length", "width", "center"]

    def number_list(key, value, n):
        try:
            vals = [float(x) for x in value.split(",")]
        except ValueError:
            vals = []
        if len(vals) != n:
            raise ValueError(f"--sole {text!r}: {key} needs {n} number{'s' if n > 1 else ''}, got {value!r} "
                             f"(expected {SOLE_SYNTAX})")
        return vals if n > 1 else vals[0]

    counts = {"length": 1, "width": 1, "center": 3, "rpy": 3}
    for part in parts[2:]:
        if "=" in part:
            key, _, value = part.partition("=")
            key = key.strip().lower()
            if key == "normal":
                sole["normal"] = value.strip()
            elif key in counts:
                sole[key] = number_list(key, value, counts[key])
            else:
                raise ValueError(f"--sole {text!r}: unknown key {key!r} (rpy, normal, length, width, center)")
        elif positional:
            key = positional.pop(0)
            sole[key] = number_list(key, part, counts[key])
        else:
            raise ValueError(f"--sole {text!r}: too many parts (expected {SOLE_SYNTAX})")
    if "rpy" in sole and "normal" in sole:
        raise ValueError(f"--sole {text!r}: give rpy= or normal=, not both")
    return sole


def _build(args) -> int:
    from pathlib import Path

    from fmu_src.build import BUILD, build_all, build_human, build_platform, build_urdf
    dest = Path(args.dest) if args.dest else BUILD
    if args.platform:
        paths = [build_platform(Path(args.platform), dest)]
    elif args.human:
        if args.urdf or args.sole or args.srdf or args.posture:
            raise ValueError("--human builds the person of --height, --mass, --sex: "
                             "leave out --urdf, --sole, --srdf, --posture")
        missing = [f"--{name}" for name in ("height", "mass", "sex") if getattr(args, name) is None]
        if missing:
            raise ValueError(f"--human needs {', '.join(missing)} (stature m, body mass kg, male or female), "
                             "e.g. --height 1.80 --mass 80 --sex male")
        paths = [build_human(args.height, args.mass, args.sex, dest, support=args.support)]
    elif args.mass is not None or args.sex is not None:
        raise ValueError("--mass and --sex need --human")
    elif args.urdf:
        if not args.sole:
            raise ValueError(f"--urdf needs at least one --sole {SOLE_SYNTAX}")
        paths = [build_urdf(Path(args.urdf), [_parse_sole(s) for s in args.sole], dest,
                            initial_height=args.height or 0.0, support=args.support,
                            srdf=Path(args.srdf) if args.srdf else None, posture=args.posture)]
    else:
        if args.sole or args.srdf or args.posture:
            raise ValueError("--sole, --srdf and --posture need --urdf FILE")
        paths = build_all(dest)
    for p in paths:
        print(f"built {p}")
    return 0


def _cosim(args) -> int:
    if args.export_ssp:
        from co_sim.ssp import export_ssp
        out = args.out or f"results/ssp/{Path(args.case).stem}"
        path = export_ssp(args.case, out_dir=out, stop_time=args.stop_time)
        print(f"{args.case}: wrote {path} and its SystemStructure.ssd (run it in libcosim: co_sim.osp.run_in_libcosim)")
        return 0
    if args.export_osp:
        from co_sim.osp import export_osp
        path = export_osp(args.case, out_dir=args.out or f"results/osp/{Path(args.case).stem}",
                          stop_time=args.stop_time)
        print(f"{args.case}: wrote {path} (run it in libcosim: co_sim.osp.run_in_libcosim)")
        return 0
    from co_sim.master import run_case
    result = run_case(args.case, stop_time=args.stop_time, out_dir=args.out or f"results/cosim/{Path(args.case).stem}",
                      progress=False if args.quiet else None, initialization=args.initialization)
    print(f"{args.case}: {len(result.rows)} rows, {len(result.events)} events; {result.message}")
    for t, name, old, new in result.events:
        print(f"  t={t:.9f} s  {name}: " + (f"{old} -> {new}" if old is not None else f"initially {new}"))
    for name, path in result.paths.items():
        print(f"  {name}: {path}")
    return 0 if result.completed else 3


def _mii(args) -> int:
    from co_sim.mii import load_mii_case, run_mii, summary_lines, write_report
    case = load_mii_case(args.case)
    if args.minutes is not None:
        if not args.minutes > 0:
            raise ValueError(f"--minutes must be > 0, got {args.minutes}")
        case.duration = 60.0 * args.minutes
    report = run_mii(case, progress=False if args.quiet else None)
    for line in summary_lines(report):
        print(line)
    for name, path in write_report(report, args.out or f"results/mii/{case.name}").items():
        print(f"  {name}: {path}")
    return 0


def _tipping(args) -> int:
    from co_sim.tipping import DIRECTIONS, MAX_RATIO, RATE, run_tipping, table_lines, write_tipping
    person = ({"model": "humanoid"} if args.person == "humanoid" else
              {"model": "human", "stature": args.stature, "mass": args.mass, "sex": args.sex})
    directions = args.directions.split(",") if args.directions else list(DIRECTIONS)
    bad = [d for d in directions if d not in DIRECTIONS]
    if bad:
        raise ValueError(f"--directions: {', '.join(bad)} unknown; give some of {', '.join(DIRECTIONS)}")
    rate = RATE if args.rate is None else args.rate
    if not 0 < rate <= 0.2:
        raise ValueError(f"--rate {rate} must be in (0, 0.2] per second (quasi-static: the default is {RATE})")
    max_ratio = MAX_RATIO if args.max_ratio is None else args.max_ratio
    if not 0 < max_ratio <= 1.0:
        raise ValueError(f"--max-ratio {max_ratio} must be in (0, 1] (the force ratio the ramp ends at; default "
                         f"{MAX_RATIO})")
    who = ("statue", "controlled") if args.who is None else (args.who,)
    results = run_tipping(person, directions, rate=rate, progress=False if args.quiet else None, who=who,
                          max_ratio=max_ratio)
    for line in table_lines(results):
        print(line)
    print(f"  table: {write_tipping(results, args.out or 'results/tipping')}")
    return 0


def _sweep(args) -> int:
    from co_sim.sweep import PartialTable, load_sweep, read_rows, run_sweep, write_sweep
    sweep = load_sweep(args.case)
    out = args.out or f"results/sweep/{Path(args.case).stem}"
    done = read_rows(out) if args.resume else []
    if done:
        print(f"{args.case}: resuming in {out}: {sum(r.get('status') == 'ok' for r in done)} runs already ok")
    rows = run_sweep(sweep, progress=False if args.quiet else None, serial=args.serial,
                     on_row=PartialTable(out, resume=args.resume), done=done)
    failed = [r for r in rows if r.get("status") != "ok"]
    for r in failed:
        print(f"  failed: sea_state {r['sea_state']}, heading {r['heading_deg']} deg, seed {r['seed']}, "
              f"person {r['person']}, deck {r.get('deck.x')}, {r.get('deck.y')}, {r.get('deck.z')}: {r['error']}")
    print(f"{args.case}: {len(rows)} runs, {len(rows) - len(failed)} ok, {len(failed)} failed")
    for name, path in write_sweep(rows, out).items():
        print(f"  {name}: {path}")
    return 0 if not failed else 3


def _export_urdf(args) -> int:
    from flier_model.models import load_model
    model = load_model(args.model)
    if not model.urdf_text:
        raise ValueError(f"model {args.model!r} has no URDF text")
    Path(args.file).parent.mkdir(parents=True, exist_ok=True)
    Path(args.file).write_text(model.urdf_text)
    print(f"wrote {args.file} ({model.n} joints, {model.total_mass:.2f} kg)")
    return 0


def _verify(args) -> int:
    from flier_model.plots import verification_figures
    from flier_model.verification import verify
    vr = verify()
    paths = verification_figures(vr, args.out)
    print(f"semi-inverse verification (Sec. 6): largest ZMP deviation of the general model = {vr.max_deviation:.3e} m")
    for name, files in paths.items():
        print(f"  {name}: {files[0]}")
    return 0


def _plot(args) -> int:
    from flier_model.plots import Result, write_figures
    paths = write_figures(Result.load(args.result), args.out)
    for name, files in paths.items():
        print(f"  {name}: {', '.join(str(f) for f in files)}")
    return 0


def _report(args) -> int:
    from flier_model.plots import Result, report
    path = report(Result.load(args.result), args.out)
    print(f"report: {path.resolve()}")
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
    b = sub.add_parser("build", help="build the FMUs (all, one of a URDF model, or a person) into build/")
    b.add_argument("--dest", help="output directory (default build/)")
    b.add_argument("--urdf", help="a floating-base URDF file to build an FMU of")
    b.add_argument("--sole", action="append", help=f"{SOLE_SYNTAX.replace('%', '%%')}, a rectangular sole (m, rad; "
                   "what is left out comes from the link's collision box); repeat, first the right foot")
    b.add_argument("--srdf", help="an SRDF file whose group state is the reference posture (e.g. talos.srdf)")
    b.add_argument("--posture", help="the SRDF group state (default half_sitting)")
    b.add_argument("--height", type=float, default=None, help="with --urdf: default initial.height, m (0); "
                   "with --human: the person's stature, m")
    b.add_argument("--human", action="store_true", help="build Human.fmu, a person of --height, --mass, --sex "
                   "(de Leva 1996 segments on the paper humanoid's joints)")
    b.add_argument("--mass", type=float, default=None, help="with --human: body mass, kg")
    b.add_argument("--sex", default=None, help="with --human: male or female (de Leva's two tables)")
    b.add_argument("--support", type=int, default=3, help="default support code (1, 2, 3)")
    b.add_argument("--platform", help="a pythonfmu slave script (your own platform): built with this project's "
                   "FMI layer (docs/fmi-masters.md)")
    c = sub.add_parser("cosim", help="run a co-simulation case file with fmpy")
    c.add_argument("case")
    c.add_argument("--out", help="output directory (default results/cosim/NAME; with --export-osp results/osp/NAME)")
    c.add_argument("--initialization", default="ordered",
                   help="ordered (default: the FMUs exit initialisation in the case's order) or rounds (libcosim's)")
    c.add_argument("--export-osp", action="store_true",
                   help="write the case as an Open Simulation Platform OspSystemStructure.xml instead of running it")
    c.add_argument("--export-ssp", action="store_true",
                   help="write the case as an SSP 1.0 package instead of running it")
    c.add_argument("--stop-time", type=float, default=None, help="override the case's stop time, s")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    m = sub.add_parser("mii", help="count MIIs of a person at a ship's deck point, next to Graham's estimator")
    m.add_argument("case", help="an MII case file (TOML; co_sim/cases/mii_*.toml)")
    m.add_argument("--out", help="output directory (default results/mii/NAME)")
    m.add_argument("--minutes", type=float, default=None, help="override the case's minutes of sea")
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    w = sub.add_parser("sweep",
                       help="run a grid of MII cases (sea states, headings, deck points, seeds, persons) on Dask")
    w.add_argument("case", help="a sweep file (TOML; co_sim/sweeps/*.toml)")
    w.add_argument("--out", help="output directory (default results/sweep/NAME)")
    w.add_argument("--serial", action="store_true", help="run in this process, without Dask")
    w.add_argument("--resume", action="store_true",
                   help="run only the points without an ok row in the output directory (a sweep interrupted "
                        "or run in parts goes on; its rows are kept)")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    tp = sub.add_parser("tipping",
                        help="force ratios where a person tips on slow ramps of the deck's acceleration and tilt")
    tp.add_argument("--person", choices=("human", "humanoid"), default="human")
    tp.add_argument("--stature", type=float, default=1.80, help="the human's stature, m (default 1.80)")
    tp.add_argument("--mass", type=float, default=80.0, help="the human's mass, kg (default 80)")
    tp.add_argument("--sex", default="male", help="male (default) or female")
    tp.add_argument("--directions", help="comma-separated: forward, aft, port, starboard, roll, pitch (default all)")
    tp.add_argument("--rate", type=float, default=None, help="force ratio per second (default co_sim.tipping.RATE)")
    tp.add_argument("--max-ratio", type=float, default=None,
                    help="the force ratio the ramp ends at (default co_sim.tipping.MAX_RATIO, 0.4)")
    tp.add_argument("--who", choices=("statue", "controlled"), help="one of the two only (default both)")
    tp.add_argument("--out", help="output directory (default results/tipping)")
    tp.add_argument("--quiet", action="store_true", help="no progress bar")
    e = sub.add_parser("export-urdf", help="write a built-in model as URDF")
    e.add_argument("model", help="paper_humanoid, bioloid or talos_reduced")
    e.add_argument("file")
    v = sub.add_parser("verify", help="the paper's Sec. 6 semi-inverse ZMP check, with its figures")
    v.add_argument("--out", default="results/verify", help="figure directory (default results/verify)")
    p = sub.add_parser("plot", help="draw every figure of a result directory (PNG and SVG)")
    p.add_argument("result")
    p.add_argument("--out", help="figure directory (default RESULT/figures)")
    r = sub.add_parser("report", help="one self-contained HTML page of a result directory")
    r.add_argument("result")
    r.add_argument("--out", help="HTML file (default RESULT/report.html)")
    args = parser.parse_args(argv)
    commands = {"simulate": _simulate, "build": _build, "cosim": _cosim, "mii": _mii, "sweep": _sweep,
                "tipping": _tipping, "export-urdf": _export_urdf, "verify": _verify, "plot": _plot, "report": _report}
    try:
        return commands[args.command](args)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"flier: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
