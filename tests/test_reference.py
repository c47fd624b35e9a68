"""Fresh runs of the reference cases against their pinned `*_ref.csv` (flier_model/data/): the
demonstration's event times and Table 1, the Bioloid squat's hip drop and ZMP range, the
Sec. 6 verification's deviation. A failure names every quantity that moved, by how much."""
import pytest

from flier_model import reference


@pytest.mark.slow
@pytest.mark.parametrize("case", reference.CASES)
def test_a_fresh_run_gives_the_pinned_values(case):
    path = reference.path_of(case)
    assert path.is_file(), f"{path} is missing: python -m flier_model.reference --update {case}"
    moved = reference.compare(reference.read(path), reference.run_case(case))
    assert not moved, f"{case}: values moved from {path.name} (if meant, re-pin with " \
                      f"`python -m flier_model.reference --update {case}` and say why):\n" + "\n".join(moved)


def test_the_comparison_names_what_moved():
    pinned = [reference.Pinned("a", 1.0, 1e-6, "s", "x"), reference.Pinned("b", 2.0, 1e-6, "m", "y")]
    fresh = [reference.Pinned("a", 1.0 + 2e-6, 1e-6, "s", "x"), reference.Pinned("c", 3.0, 1e-6, "m", "z")]
    moved = reference.compare(pinned, fresh)
    assert any(m.startswith("a (x) moved") for m in moved)
    assert any(m.startswith("b (y) is gone") for m in moved) and any(m.startswith("c (z) is new") for m in moved)
    assert reference.compare(pinned, pinned) == []
