"""The opening of a child host's script in which the project is not importable (no working tree
on the path, the editable install's finder removed): what such a host runs must come from the
sources packed in the FMUs."""


def project_hidden(root: str) -> str:
    """Python lines that hide the checkout at `root` and stop the child if the project is still found."""
    return f"""
import sys
sys.meta_path = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
sys.path = [p for p in sys.path if p not in ("", {root!r}) and "__editable__" not in p]
sys.path_importer_cache.clear()
import importlib.util
if importlib.util.find_spec("flier_model") is not None:
    raise SystemExit("the project is still importable: the test would prove nothing")
"""
