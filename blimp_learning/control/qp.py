"""The MPC's QP (control/mpc.py): its matrices, a fixed sparsity pattern, OSQP's status names, solve times.

Variables z = [s_1..s_N | a_0..a_{N−1} | e_1..e_N] (states, actions, slacks of the soft box).
"""
import math
from typing import Tuple

import numpy as np
import osqp
import scipy.sparse as sp

from blimp_learning.control.envelope import TANGENTS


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


def hessian(W, r: np.ndarray, R_delta: float, slack_weight: float) -> np.ndarray:
    """OSQP's P (twice the cost's quadratic form): state weights W_1..W_N, action weights r (N,)."""
    N = len(W)
    H = np.zeros((5 * N, 5 * N))
    for k in range(N):
        H[2 * k:2 * k + 2, 2 * k:2 * k + 2] = W[k]
    iu, ie = np.arange(2 * N, 3 * N), np.arange(3 * N, 5 * N)
    H[iu, iu] = r + R_delta * np.r_[np.full(N - 1, 2.0), 1.0]   # a_k in two Δ terms, a_{N−1} in one
    H[iu[1:], iu[:-1]] = H[iu[:-1], iu[1:]] = -R_delta
    H[ie, ie] = slack_weight
    return 2.0 * H


def constraint_matrix(A: np.ndarray, Bs, lag: float, envelope=None) -> np.ndarray:
    """The constraint rows: dynamics, soft box, slack, action limits, stopping envelope.

    s_{k+1} − A s_k − B_k ((1 − κ) a_k + κ a_{k−1}) (κ = ``lag``; a_{−1}'s term is in the
    right-hand side); s + e (≥ lo); s − e (≤ hi); e (≥ 0); a (in limits); then, for
    ``envelope`` = (c of the ceiling's tangents, c of the floor's), per tangent and step
    ±ḣ_k ± c_j h_k − e_k^ḣ ≤ b_j, relaxed by ḣ's slack (None: those rows stay in the pattern, empty).
    """
    N, eye = len(Bs), np.eye(2 * len(Bs))
    M = np.zeros((9 * N + 2 * len(TANGENTS) * N, 5 * N))
    for k in range(N):
        M[2 * k:2 * k + 2, 2 * k:2 * k + 2] = np.eye(2)
        M[2 * k:2 * k + 2, 2 * N + k] = -(1.0 - lag) * Bs[k][:, 0]
        if k:
            M[2 * k:2 * k + 2, 2 * k - 2:2 * k] = -A
            M[2 * k:2 * k + 2, 2 * N + k - 1] = -lag * Bs[k][:, 0]
    iS, iE = slice(0, 2 * N), slice(3 * N, 5 * N)
    M[2 * N:4 * N, iS], M[2 * N:4 * N, iE] = eye, eye
    M[4 * N:6 * N, iS], M[4 * N:6 * N, iE] = eye, -eye
    M[6 * N:8 * N, iE] = eye
    M[8 * N:9 * N, 2 * N:3 * N] = np.eye(N)
    if envelope is None:
        return M
    row, k = 9 * N, np.arange(N)
    for sign, c in zip((1.0, -1.0), envelope, strict=True):
        for cj in c:
            M[row + k, 2 * k + 1], M[row + k, 2 * k] = sign, sign * cj
            M[row + k, 3 * N + 2 * k + 1] = -1.0
            row += N
    return M
