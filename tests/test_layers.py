"""The packages' layers: flier_model (the library) imports neither fmu_src nor co_sim; fmu_src (the
FMI layer) imports only flier_model; co_sim and the command line sit on top. Read from the source
with ast (every import statement, at any depth, and importlib / __import__ calls with a literal
name), so a lazy import inside a function counts as much as one at the top. And the master finds
a case's named postures inside the FMU, not in the project's model modules."""
import ast
import json
import shutil
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("flier_model", "fmu_src", "co_sim")
FORBIDDEN = {"flier_model": {"fmu_src", "co_sim"}, "fmu_src": {"co_sim"}, "co_sim": set()}


def _dynamic_name(call: ast.Call) -> str | None:
    """The literal module name of importlib.import_module("x.y") or __import__("x") (the leading
    literal part of an f-string), else None."""
    f = call.func
    named = ((isinstance(f, ast.Attribute) and f.attr == "import_module")
             or (isinstance(f, ast.Name) and f.id in ("import_module", "__import__")))
    if not named or not call.args:
        return None
    arg = call.args[0]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value
    if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
        return str(arg.values[0].value)
    return None


def imported_modules(source: str, module: str) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in `source`, the source of `module` (dotted:
    relative imports are resolved against its package)."""
    package = module.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                out.append((node.lineno, ".".join([*base, *([node.module] if node.module else [])])))
            else:
                out.append((node.lineno, node.module))
        elif isinstance(node, ast.Call) and (name := _dynamic_name(node)):
            out.append((node.lineno, name))
    return out


def project_imports(root: Path = ROOT):
    """(package, file relative to root, line, imported module) for every import of the packages."""
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            module = ".".join(path.relative_to(root).with_suffix("").parts)
            for line, name in imported_modules(path.read_text(), module):
                yield package, path.relative_to(root), line, name


def layer_violations(root: Path = ROOT) -> list[str]:
    """'file:line imports module' for every import that reaches a layer above the file's."""
    return [f"{file}:{line} imports {name}" for package, file, line, name in project_imports(root)
            if name.split(".")[0] in FORBIDDEN[package]]


def test_no_package_imports_a_layer_above_it():
    assert layer_violations() == []


def test_every_package_is_read():
    """The check sees the imports it is meant to police (the upward ones it allows included)."""
    seen = {package: set() for package in PACKAGES}
    for package, _, _, name in project_imports():
        seen[package].add(name.split(".")[0])
    assert "flier_model" in seen["fmu_src"] and {"flier_model", "fmu_src"} <= seen["co_sim"]


@pytest.mark.parametrize("planted", [
    "from co_sim.master import run_case\n",
    "import fmu_src.build\n",
    "def f():\n    from ..co_sim import master\n",
    "import importlib\nimportlib.import_module('co_sim.master')\n",
    "import importlib\nimportlib.import_module(f'fmu_src.{1}')\n",
])
def test_a_planted_upward_import_in_the_library_is_found(tmp_path, planted):
    for package in PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    (tmp_path / "flier_model" / "planted.py").write_text(planted)
    violations = layer_violations(tmp_path)
    assert len(violations) == 1 and violations[0].startswith("flier_model/planted.py:")


def test_a_planted_import_of_co_sim_in_the_fmi_layer_is_found(tmp_path):
    for package in PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    boat = tmp_path / "fmu_src" / "Boat.py"
    boat.write_text(boat.read_text().replace("from flier_model import platforms", "from co_sim import platforms"))
    assert layer_violations(tmp_path) == ["fmu_src/Boat.py:4 imports co_sim"]


def test_the_master_takes_named_postures_from_the_fmu(fmus, tmp_path):
    """A Flier.fmu whose resources/postures.json says another "stand": the case's initial.q follows
    the FMU, not flier_model.models.paper_humanoid; an FMU without the file names what is missing."""
    from co_sim.master import CaseError, load_case
    from flier_model.models.paper_humanoid import POSTURES

    with zipfile.ZipFile(fmus["Flier"]) as z:
        carried = json.loads(z.read("resources/postures.json"))
    assert carried == {"model": "paper_humanoid", "postures": {k: list(q) for k, q in POSTURES.items()}}

    def rewritten(name: str, postures: dict | None) -> Path:
        out = tmp_path / name / "Flier.fmu"
        out.parent.mkdir()
        with zipfile.ZipFile(fmus["Flier"]) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                if item.filename != "resources/postures.json":
                    dst.writestr(item, src.read(item))
            if postures is not None:
                dst.writestr("resources/postures.json", json.dumps(postures))
        return out

    n = len(POSTURES["stand"])
    other = [0.01 * (i + 1) for i in range(n)]
    case = tmp_path / "case.toml"
    case.write_text('stop_time = 0.01\nstep = 0.001\n[[fmu]]\nname = "flier"\npath = "{}"\n'
                    '[fmu.parameters]\n"initial.q" = "stand"\n')
    text = case.read_text()
    case.write_text(text.format(rewritten("other", {"model": "mine", "postures": {"stand": other}})))
    params = load_case(case)["fmu"][0]["parameters"]
    assert [params[f"initial.q[{i}]"] for i in range(1, n + 1)] == other

    case.write_text(text.format(rewritten("none", None)))
    with pytest.raises(CaseError, match=r"no named postures for modelIdentifier 'Flier' \(the FMU carries no "
                                        r"resources/postures.json\)"):
        load_case(case)
