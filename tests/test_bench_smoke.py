"""Smoke check of the speed benchmark (benchmarks/bench.py): with --quick it builds its FMUs and
prints its table. Never a timing assertion (timings are the benchmark's business, `make bench`);
only B2 and B4 run here, which need no MuJoCo."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_bench_quick_prints_the_table():
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench.py"), "--quick", "--only", "B2,B4",
                          "--b1-seconds", "0.05", "--b2-seconds", "0.03"],
                         check=False, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert run.returncode == 0, run.stderr[-3000:]
    out = run.stdout
    assert "machine:" in out and "versions:" in out
    table = out[out.index("Summary"):]
    for target in ("B2", "B4"):
        line = next(line for line in table.splitlines() if line.startswith(target))
        assert ("met" in line) and ("s/s" in line or "RT" in line), line
