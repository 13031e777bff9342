"""Cholesky factors that survive near-singular covariances, and their block extension."""
import numpy as np
from scipy.linalg import LinAlgError, lapack, solve_triangular

JITTER_START = 1e-10   # relative to the mean diagonal
JITTER_MAX = 1e-4


def cholesky(K: np.ndarray, jitter: float = 0.0):
    """Lower Cholesky factor of K (N, N), adding diagonal jitter when LAPACK refuses.

    Only the lower triangle of K is read. ``jitter`` is an absolute amount to start from
    (e.g. what the last factorisation needed). Returns (L, jitter_used); L's upper triangle
    is not cleaned. Raises LinAlgError when even JITTER_MAX × mean diagonal fails.
    """
    if jitter == 0.0:   # the common case: no diagonal scan before LAPACK is asked
        c, info = lapack.dpotrf(K, lower=1, clean=0, overwrite_a=0)
        if info == 0 and np.isfinite(np.sum(np.diagonal(c))):   # a NaN anywhere reaches the diagonal
            return c, 0.0
    scale = float(np.mean(np.diag(K))) if K.shape[0] else 1.0
    if not np.isfinite(scale) or scale <= 0:
        raise LinAlgError('covariance has a non-finite or non-positive diagonal')
    tried = jitter
    while True:
        if tried > 0.0:
            A = K.copy()
            A[np.diag_indices_from(A)] += tried
            c, info = lapack.dpotrf(A, lower=1, clean=0, overwrite_a=1)
            if info == 0 and np.isfinite(np.sum(np.diagonal(c))):
                return c, tried
        tried = max(tried * 10.0, JITTER_START * scale)
        if tried > JITTER_MAX * scale:
            raise LinAlgError(f'covariance is not positive definite even with jitter {tried:.3g}')


def cholesky_append(L11: np.ndarray, K21: np.ndarray, K22: np.ndarray):
    """Factor of [[K11, K21ᵀ], [K21, K22]] from L11 (lower factor of K11): O(N² k) for k new rows.

    K21 (k, N), K22 (k, k). Returns the (N+k, N+k) lower factor (upper triangle zero) and the
    extra jitter the new diagonal block needed (0 when none).
    """
    N, k = L11.shape[0], K22.shape[0]
    L21 = solve_triangular(L11, K21.T, lower=True, check_finite=False).T
    L22, used = cholesky(K22 - L21 @ L21.T)
    L = np.zeros((N + k, N + k))
    L[:N, :N] = L11
    L[N:, :N] = L21
    L[N:, N:] = np.tril(L22)
    return L, used
