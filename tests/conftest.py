import pytest

from fmu_src.build import BUILD, build_all


@pytest.fixture(scope="session")
def fmus():
    """Every FMU, built once per test session into build/ (where the case files look)."""
    return {p.stem: p for p in build_all(BUILD)}
