"""Superseded by benchmarks/bench.py (issue 10's targets B1-B4; `make bench`): this name runs
its B1, the paper demonstration through fmpy at 1 ms against MuJoCo at 1 ms, made fair as
bench.py's docstring says. Arguments are bench.py's (e.g. --quick, --repeat N)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench import main

if __name__ == "__main__":
    sys.exit(main(["--only", "B1", *sys.argv[1:]]))
