"""The documentation against what it documents: the README's code runs and prints what its
comments say, every link stays inside the repository and finds its file, and the generated FMU
interface page is current and lists every variable of every built FMU's model description."""
from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
TOUCH_DOWN = math.sqrt(2 * 0.1034 / 9.81)  # the demonstration's free fall from 0.1034 m (analytic)


def python_blocks(markdown: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", markdown, flags=re.S)


def test_readme_is_short_and_its_examples_are_five_lines_at_most():
    text = README.read_text()
    assert text.count("\n") <= 300
    blocks = python_blocks(text)
    assert len(blocks) == 2  # the library, then an FMU in fmpy
    assert all(len(b.strip().splitlines()) <= 5 for b in blocks)
    for command in ("make demo", "make test"):
        assert f"\n{command} " in text


@pytest.mark.slow
def test_readme_code_blocks_run_and_print_what_they_say(fmus, tmp_path, monkeypatch, capsys):
    """Each ```python block of README.md, run as written from a fresh folder that has the built
    FMUs at build/: the library's first event and Flier.fmu's `impact.time` are the touch-down
    of the analytic free fall, the FMU ends on its full right sole."""
    (tmp_path / "build").symlink_to(fmus["Flier"].parent, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    library, fmu = python_blocks(README.read_text())

    scope: dict = {}
    exec(compile(library, "README.md (library)", "exec"), scope)
    first = scope["result"].events[0]
    assert (first.kind, first.sole) == ("impact", "right_foot")
    assert first.t == pytest.approx(TOUCH_DOWN, abs=1e-9)
    assert (tmp_path / "results" / "paper-drop" / "events.csv").is_file()
    assert f"t={TOUCH_DOWN:.9f} s" in capsys.readouterr().out

    scope = {}
    exec(compile(fmu, "README.md (fmpy)", "exec"), scope)
    result = scope["result"]
    assert result["impact.time"][-1] == pytest.approx(TOUCH_DOWN, abs=1e-9)
    assert result["right_foot.contact"][-1] == 1
    assert f"{TOUCH_DOWN:.9f}"[:8] in capsys.readouterr().out


def test_every_relative_link_of_the_pages_finds_its_file_inside_the_repository():
    pages = [README, ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "fmu_src" / "README.md"]
    assert {"fmu-interface.md", "operability.md", "speed.md", "assumptions.md", "friction.md", "tests.md",
            "method.md"} <= {p.name for p in pages}
    broken = []
    for page in pages:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if re.match(r"[a-z]+://", target):
                continue
            path = (page.parent / target).resolve()
            if not (path.is_relative_to(ROOT) and path.exists()):
                broken.append(f"{page.relative_to(ROOT)}: {target}")
    assert not broken
    assert not [p for p in pages if "../shared" in p.read_text() or "/work/" in p.read_text()]


def test_committed_fmu_interface_page_is_current():
    from fmu_src.interface_doc import PAGE, render

    assert PAGE.read_text() == render(), "docs/fmu-interface.md is stale: run `python -m fmu_src.interface_doc`"


def _page_variables(page: str) -> dict[str, set[tuple[str, str, str]]]:
    """(name, causality, FMI type) of every variable the page lists, per FMU, its rows expanded:
    `[j]` to 1..n (n from the section's "n = N joints"), `<foot>` to both soles."""
    out = {}
    for name, body in re.findall(r"^## (\w+)\.fmu\n(.*?)(?=^## |\Z)", page, flags=re.S | re.M):
        n = re.search(r"n = (\d+) joints", body)
        found = set()
        for var, causality, kind in re.findall(r"^\| `([^`]+)` \| (\w+) \| \**(\w+)\** \|", body, flags=re.M):
            names = [var.replace("[j]", f"[{j}]") for j in range(1, int(n.group(1)) + 1)] if "[j]" in var else [var]
            names = [x.replace("<foot>", f) for x in names for f in ("right_foot", "left_foot")] \
                if "<foot>" in var else names
            found |= {(x, causality, kind) for x in names}
        out[name] = found
    return out


def test_fmu_interface_page_lists_every_variable_of_every_built_fmu(fmus, tmp_path):
    """The page against the model descriptions pythonfmu wrote into the built FMUs (read by
    fmpy): the same variables, with the same causality and FMI type (Integer marked), for every
    FMU `flier build` writes and a Human.fmu."""
    from fmpy import read_model_description

    from fmu_src.build import build_human
    from fmu_src.interface_doc import HUMAN, PAGE

    built = {**fmus, "Human": build_human(HUMAN["height"], HUMAN["mass"], HUMAN["sex"], tmp_path)}
    listed = _page_variables(PAGE.read_text())
    assert set(listed) == set(built)
    for name, path in built.items():
        declared = {(v.name, v.causality, v.type) for v in read_model_description(str(path)).modelVariables}
        assert listed[name] == declared, name
    assert ("support", "parameter", "Integer") in listed["Flier"]
    assert ("right_foot.contact", "output", "Integer") in listed["Flier"]
