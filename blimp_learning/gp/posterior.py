"""The exact posterior of the process-convolution MOGP: its precomputed factors and prediction.

For observed pairs (x_p, output t_p, y_p) and the covariance K of docs/architecture.md §5 it
keeps the lower Cholesky factor L of K + Λ (Λ = diag σ_{t_p}², any jitter included) and
α = (K + Λ)⁻¹ y; the latent posterior at x is mean_i(x) = k_i(x)ᵀ α and
cov_ij(x, x') = C_ij(x − x') − (L⁻¹ k_i(x))ᵀ (L⁻¹ k_j(x')). Same interface as
``sparse.SparsePosterior`` (predict, cov, mean_gradient, add), so the model delegates to either.
All arrays are in the MOGP's standardised units.
"""
import numpy as np
from scipy.linalg import LinAlgError, cho_solve, lapack, solve
from scipy.linalg.blas import dtrmm

from .kernel import TrainCovariance, cross_cov, mean_gradient, prior_cov
from .likelihood import LOG_2PI
from .linalg import cholesky, cholesky_append

# Candidates per block when whitening: a block's cross-covariances (m·256 × P doubles, 0.8 MB at
# m = 2, P = 200) stay in cache through the kernel, the triangular product and the sums.
# information_gain of 10,000 candidates at P = 200 (bench_active's setting), best of 10:
# blocks of 128 35–36 ms, 256 34–35, 512 35–36, 1024 36–38, 2048 41.
PREDICT_BLOCK = 256


class ExactPosterior:
    """Exact posterior over pairs X (P, D), t (P,), y (P,) under ``params`` (standardised units).

    ``noise_var`` (m,): the σ_i² (with any jitter) each observation of output i carries. The
    factorisation may add diagonal jitter: ``jitter`` is how much it needed.
    """

    def __init__(self, params: dict, X: np.ndarray, t: np.ndarray, y: np.ndarray,
                 noise_var: np.ndarray):
        self.params = params
        self.m = params['v'].shape[0]
        self.noise_var = np.asarray(noise_var, dtype=float)
        K = cross_cov(params, X, t, X, t)
        K[np.diag_indices_from(K)] += self.noise_var[t]
        c, self.jitter = cholesky(K)
        self.noise_var = self.noise_var + self.jitter
        self.X, self.t, self.y = X, t, y
        self.L = np.tril(c)
        self._solve()

    def _solve(self) -> None:
        self._predict_cache = None   # L or the pairs changed: rebuilt when asked
        self.alpha = cho_solve((self.L, True), self.y, check_finite=False)

    def log_likelihood(self) -> float:
        """The log likelihood log N(y; 0, K + Λ) of the pairs held, standardised units."""
        return (-0.5 * float(self.y @ self.alpha) - float(np.sum(np.log(np.diag(self.L))))
                - 0.5 * self.y.size * LOG_2PI)

    def add(self, X: np.ndarray, t: np.ndarray, y: np.ndarray) -> float:
        """Condition on more pairs by extending L by a block (O(P² k)).

        Returns the extra jitter the new rows needed (0.0 normally).
        """
        if t.size == 0:
            return 0.0
        K21 = cross_cov(self.params, X, t, self.X, self.t)
        K22 = cross_cov(self.params, X, t, X, t)
        K22[np.diag_indices_from(K22)] += self.noise_var[t]
        self.L, extra = cholesky_append(self.L, K21, K22)
        self.X = np.vstack([self.X, X])
        self.t = np.concatenate([self.t, t])
        self.y = np.concatenate([self.y, y])
        self._solve()
        return extra

    def _predictor(self):
        """(k, W): the cross-covariance to the pairs (a TrainCovariance) and W = L⁻¹.

        Built once per conditioning. With W explicit, the whitened cross-covariance W kᵀ is a
        triangular matrix product (BLAS trmm), 2.3× faster than a triangular solve
        (20,000 right-hand sides, P = 200). Measured on a fitted blimp model (cond(K) 8e9): W kᵀ
        agrees with the solve to 2e-11 of its largest entry; variances 1e-9 of the prior agree to
        6e-6 relative, and both paths are ~2e-6 from an extended-precision reference there.
        """
        if self._predict_cache is None:
            W, info = lapack.dtrtri(self.L, lower=1)
            if info != 0:
                raise LinAlgError(f'Cholesky factor is singular (dtrtri info {info})')
            self._predict_cache = (TrainCovariance(self.params, self.X, self.t), np.asfortranarray(W))
        return self._predict_cache

    def _whitened(self, Z: np.ndarray):
        """The mean (n, m) and V (m, n, P) at Z (n, D): V[i] = (L⁻¹ k_i(Z, ·)ᵀ)ᵀ."""
        k, W = self._predictor()
        Ks = k(Z)                                                    # (m, n, P)
        m, n, P = Ks.shape
        mean = (Ks @ self.alpha).T                                   # before trmm overwrites Ks
        V = dtrmm(1.0, W, Ks.reshape(m * n, P).T, lower=1, overwrite_b=1)   # W Ksᵀ in place
        return mean, V.T.reshape(m, n, P)

    def predict(self, Z: np.ndarray, full_cov: bool = False):
        """Mean (n, m) and variance (n, m) or cross-covariance (n, m, m) of f at Z (n, D)."""
        mean, V = self._whitened(Z)
        C0 = prior_cov(self.params)
        if full_cov:
            return mean, C0[None] - np.einsum('icp,jcp->cij', V, V)
        return mean, np.diag(C0)[None] - np.einsum('icp,icp->ci', V, V)

    def variance(self, i: int, Z: np.ndarray) -> np.ndarray:
        """The variance (n,) of output i alone at Z (n, D): ``predict``'s, with 1/m of its work."""
        k, W = self._predictor()
        V = dtrmm(1.0, W, k.output(i, Z).T, lower=1, overwrite_b=1)   # (P, n)
        return prior_cov(self.params)[i, i] - np.einsum('pn,pn->n', V, V)

    def cov(self, Za: np.ndarray, Zb: np.ndarray) -> np.ndarray:
        """Posterior covariance (m·n_a, m·n_b) between all outputs at Za and Zb, output-major."""
        m, P = self.m, self.L.shape[0]

        def whitened(Z):   # (m·n, P), output-major rows
            blocks = [self._whitened(Z[s:s + PREDICT_BLOCK])[1] for s in range(0, Z.shape[0], PREDICT_BLOCK)]
            return np.concatenate(blocks, axis=1).reshape(-1, P)
        Va = whitened(Za)
        Vb = Va if Zb is Za else whitened(Zb)
        ta, tb = np.repeat(np.arange(m), Za.shape[0]), np.repeat(np.arange(m), Zb.shape[0])
        prior = cross_cov(self.params, np.tile(Za, (m, 1)), ta, np.tile(Zb, (m, 1)), tb)
        return prior - Va @ Vb.T

    def held_out_mean(self, blocks) -> np.ndarray:
        """The mean (P,) at each pair of ``blocks`` (index arrays into the pairs) given the others.

        Leaving a block b out in closed form: y_b − [(K + Λ)⁻¹]_bb⁻¹ α_b is the mean at b of the
        posterior conditioned on every other pair (the block form of leave-one-out, Rasmussen &
        Williams 2006 §5.4.2), with (K + Λ)⁻¹ = Wᵀ W for W = L⁻¹. Pairs in no block are NaN.
        """
        W = self._predictor()[1]
        mean = np.full(self.y.shape, np.nan)
        for b in blocks:
            Wb = W[:, b]
            mean[b] = self.y[b] - solve(Wb.T @ Wb, self.alpha[b], assume_a='pos', check_finite=False)
        return mean

    def mean_gradient(self, i: int, Z: np.ndarray) -> np.ndarray:
        """The gradient d mean_i / dz at each row of Z (n, D): ∂k_i(z, ·)/∂z · α."""
        return mean_gradient(self.params, i, Z, self.X, self.t, self.alpha)
