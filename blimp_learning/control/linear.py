"""Linear-model facts shared by the learner's settings and the controllers (numpy only)."""
import math

import numpy as np


def controllable(A: np.ndarray, B: np.ndarray) -> bool:
    """Kalman's rank test: [B, AB, ..., A^(n-1) B] has rank n."""
    blocks, block = [], B
    for _ in range(A.shape[0]):
        blocks.append(block)
        block = A @ block
    return np.linalg.matrix_rank(np.hstack(blocks)) == A.shape[0]


def min_time(h0: float, v0: float, h1: float, v1: float, accel: float) -> float:
    """Minimum time [s] from (h0, v0) to (h1, v1) of ḧ = u, |u| ≤ accel (bang-bang, one switch)."""
    h0, v0, h1, v1 = (float(x) for x in (h0, v0, h1, v1))   # Python floats: a far-off state gives inf quietly
    best = math.inf
    for u in ((accel, -accel) if accel > 0 else ()):
        vm2 = u * (h1 - h0) + 0.5 * (v0 * v0 + v1 * v1)   # speed² at the switch
        for vm in ((math.sqrt(vm2), -math.sqrt(vm2)) if vm2 >= 0 else ()):
            t1, t2 = (vm - v0) / u, (vm - v1) / u
            if t1 >= -1e-12 and t2 >= -1e-12:
                best = min(best, t1 + t2)
    return best
