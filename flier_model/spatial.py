"""Small 3-vector helpers for the hot paths (numpy's general `cross` costs ~30x more on 3-vectors)."""
import numpy as np


def cross(a, b) -> np.ndarray:
    """a x b for two 3-vectors."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
