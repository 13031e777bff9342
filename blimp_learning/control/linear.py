"""Linear-model checks shared by the learner's settings and the controller (numpy only)."""
import numpy as np


def controllable(A: np.ndarray, B: np.ndarray) -> bool:
    """Kalman's rank test: [B, AB, ..., A^(n-1) B] has rank n."""
    blocks, block = [], B
    for _ in range(A.shape[0]):
        blocks.append(block)
        block = A @ block
    return np.linalg.matrix_rank(np.hstack(blocks)) == A.shape[0]
