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


def lag_share(tau: float, dt: float) -> float:
    """κ = (τ/dt)(1 − e^{−dt/τ}): the share of a command change a first-order lag τ holds back.

    Over the period after a change from a_{k−1} to a_k the mean thrust is (1 − κ) a_k + κ a_{k−1}:
    0.37 at τ = 0.1 s, 0.57 at 0.2 s, 0.63 at τ = dt (dt 0.25 s); 0 without a lag.
    """
    return 0.0 if tau <= 0 else (tau / dt) * -math.expm1(-dt / tau)
