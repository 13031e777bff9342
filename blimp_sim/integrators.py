"""Fixed-step explicit Runge-Kutta integration of x' = f(x, u) with u held (zero-order hold)."""
from typing import Callable

import numpy as np


def rk4(f: Callable, x: np.ndarray, u, dt: float, substeps: int = 1) -> np.ndarray:
    """Classic 4th-order Runge-Kutta over ``dt`` in ``substeps`` equal steps, u constant.

    f(x, u) -> dx/dt, broadcasting over leading batch axes of x. Global error O(h^4), h = dt/substeps.
    """
    h = dt / substeps
    for _ in range(substeps):
        k1 = f(x, u)
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x
