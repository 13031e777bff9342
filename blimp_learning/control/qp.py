"""OSQP plumbing of the MPC: a fixed sparsity pattern, readable status names, solve-time figures."""
import math
from typing import Tuple

import numpy as np
import osqp
import scipy.sparse as sp


def time_summary(times) -> Tuple[float, float]:
    """(mean, p99) of a sequence of durations, in their unit; (nan, nan) if empty."""
    t = np.asarray(times, dtype=float)
    return (float(t.mean()), float(np.percentile(t, 99))) if t.size else (math.nan, math.nan)


def status_name(status_val: int) -> str:
    """OSQP's status as a lower-case name (solved, time_limit_reached, ...)."""
    try:
        return osqp.SolverStatus(status_val).name.removeprefix('OSQP_').lower()
    except ValueError:
        return f'status_{status_val}'


def pattern(mask: np.ndarray) -> tuple:
    """(rows, cols, indptr, shape) of the CSC nonzeros of ``mask``: the fixed sparsity pattern."""
    csc = sp.csc_matrix(mask != 0)
    csc.sort_indices()
    cols = np.repeat(np.arange(mask.shape[1]), np.diff(csc.indptr))
    return csc.indices.copy(), cols, csc.indptr.copy(), mask.shape
