"""Physical constants and small 3-vector helpers (numpy only, so light modules can use them)."""
import numpy as np

GRAVITY = 9.81  # m/s^2, along -z of the world frame [choice, docs/method.md §2]


def cross(a, b) -> np.ndarray:
    """a x b for two 3-vectors."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
