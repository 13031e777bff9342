"""The sparse (DTC) posterior of the process-convolution MOGP: every observation, bounded cost.

Inducing variables u = f(Z) are the noise-free outputs of every output i at M inducing inputs Z
(Q = M·m variables, output-major: q = i·M + j). For observed pairs (x_p, output t_p, y_p) with
noise λ_p = σ_t² the posterior keeps two sufficient statistics, sums over the observations:

    S = K_uf Λ⁻¹ K_fu  (Q, Q),    r = K_uf Λ⁻¹ y  (Q,)

and from them (deterministic training conditional; Quiñonero-Candela & Rasmussen 2005, the
multi-output form of Álvarez & Lawrence 2011 with the outputs' own values as inducing variables):

    A = K_uu + S,   mean(x) = K_xu A⁻¹ r,   cov(x, x') = K_xx' − K_xu K_uu⁻¹ K_ux' + K_xu A⁻¹ K_ux'.

With Z = the observed inputs (every output observed at each) this is the exact posterior.
Adding or removing observations is a rank update of S and r, O(Q²) each; changing inducing
inputs recomputes only their rows, O(P·Q) for P observations; new hyperparameters need a new
posterior built from the observations, O(P·Q²). All arrays are in the MOGP's standardised units.
"""
import numpy as np
from scipy.linalg import LinAlgError, solve, solve_triangular

from .kernel import TrainCovariance, cross_cov, mean_gradient, prior_cov
from .linalg import cholesky

# Relative diagonal jitter on K_uu (× its mean diagonal). Long length scales make K_uu nearly
# singular (cond 4e11 on a 20-input blimp fit), and K_uu⁻¹ amplifies the rounding of S by
# cond(K_uu): with 1e-6 the whitened B = I + L⁻¹ S L⁻ᵀ keeps ~1e-6 absolute accuracy; its
# effect on the posterior is of that order (GPflow's default jitter is the same size).
JITTER = 1e-6
# Observations are folded into S in blocks of this many pairs: K_fu of a block (P_b × Q doubles,
# 3.2 MB at Q = 400) stays small while the GEMM stays efficient.
BLOCK = 1024


def inducing_pairs(Z: np.ndarray, m: int):
    """Inducing pairs for inputs Z (M, D), every output: (inputs (M·m, D), outputs (M·m,))."""
    return np.tile(Z, (m, 1)), np.repeat(np.arange(m), Z.shape[0])


class SparsePosterior:
    """DTC posterior over observations (X (P, D), t (P,), y (P,)) with inducing inputs Z (M, D).

    ``params`` is the MOGP's params dict (standardised units); ``noise_var`` (m,) the σ_i² (with
    any jitter) each observation of output i carries.
    """

    def __init__(self, params: dict, Z: np.ndarray, noise_var: np.ndarray):
        self.params = params
        self.m = params['v'].shape[0]
        self.noise_var = np.asarray(noise_var, dtype=float)
        self.S = np.zeros((0, 0))
        self.r = np.zeros(0)
        self.n_obs = 0
        self.Z = np.zeros((0, np.asarray(Z).shape[1]))
        self._set_inducing(np.asarray(Z, dtype=float))

    # ------------------------------------------------------------------ statistics
    @property
    def Q(self) -> int:
        """Number of inducing variables, M·m."""
        return self.Xu.shape[0]

    def _set_inducing(self, Z: np.ndarray) -> None:
        self.Z = Z
        self.Xu, self.tu = inducing_pairs(Z, self.m)
        self.k_u = TrainCovariance(self.params, self.Xu, self.tu)
        Kuu = cross_cov(self.params, self.Xu, self.tu, self.Xu, self.tu)
        Kuu[np.diag_indices_from(Kuu)] += JITTER * float(np.mean(np.diag(Kuu))) if Kuu.size else 0.0
        c, self.jitter = cholesky(Kuu)
        self.Luu = np.tril(c)
        self._factor = None

    def _kfu(self, X: np.ndarray, t: np.ndarray) -> np.ndarray:
        """K_fu (P, Q) for pairs (X, t): k_{t_p}(x_p, u_q)."""
        K = np.empty((X.shape[0], self.Q))
        for i in range(self.m):
            rows = np.flatnonzero(t == i)
            if rows.size:
                K[rows] = self.k_u.output(i, X[rows])   # not every output's, to keep one
        return K

    def _fold(self, X, t, y, sign: float) -> None:
        for s in range(0, X.shape[0], BLOCK):
            Xb, tb, yb = X[s:s + BLOCK], t[s:s + BLOCK], y[s:s + BLOCK]
            Kfu = self._kfu(Xb, tb)
            W = Kfu / self.noise_var[tb][:, None]
            self.S += sign * (W.T @ Kfu)
            self.r += sign * (W.T @ yb)
        self.n_obs += int(sign) * X.shape[0]
        self._factor = None

    def add(self, X: np.ndarray, t: np.ndarray, y: np.ndarray) -> None:
        """Condition on more observations: S += K_uf Λ⁻¹ K_fu, r += K_uf Λ⁻¹ y over them."""
        if self.S.shape[0] != self.Q:
            self.S, self.r = np.zeros((self.Q, self.Q)), np.zeros(self.Q)
        self._fold(X, t, y, 1.0)

    def remove(self, X: np.ndarray, t: np.ndarray, y: np.ndarray) -> None:
        """Forget observations added before (the same pairs): the exact downdate of S and r."""
        self._fold(X, t, y, -1.0)

    def set_inducing(self, Z: np.ndarray, X: np.ndarray, t: np.ndarray, y: np.ndarray) -> None:
        """Move the inducing inputs to Z (M', D), given the observations the statistics hold.

        Rows of inputs already inducing are kept; only the new inputs' rows and columns of S and r
        are computed, over all observations: O(P·Q) for each new input.
        """
        Z = np.asarray(Z, dtype=float)
        old = {row.tobytes(): j for j, row in enumerate(self.Z)}
        M_old, M = self.Z.shape[0], Z.shape[0]
        src = np.array([old.get(row.tobytes(), -1) for row in Z], dtype=np.int64)
        S_old, r_old = self.S, self.r
        self._set_inducing(Z)
        kept_new = np.flatnonzero(src >= 0)
        # Pair indices (output-major) of the kept inputs, in the new and in the old layout.
        new_q = (np.arange(self.m)[:, None] * M + kept_new[None]).ravel()
        old_q = (np.arange(self.m)[:, None] * M_old + src[kept_new][None]).ravel()
        S = np.zeros((self.Q, self.Q))
        r = np.zeros(self.Q)
        if S_old.shape[0] == self.m * M_old and old_q.size:
            S[np.ix_(new_q, new_q)] = S_old[np.ix_(old_q, old_q)]
            r[new_q] = r_old[old_q]
        fresh = np.setdiff1d(np.arange(self.Q), new_q)
        if fresh.size and X.shape[0]:
            for s in range(0, X.shape[0], BLOCK):
                Xb, tb, yb = X[s:s + BLOCK], t[s:s + BLOCK], y[s:s + BLOCK]
                Kfu = self._kfu(Xb, tb)
                W = Kfu[:, fresh] / self.noise_var[tb][:, None]
                block = W.T @ Kfu
                S[fresh] += block
                r[fresh] += W.T @ yb
            S[:, fresh] = S[fresh].T
        self.S, self.r = S, r
        self._factor = None

    # ------------------------------------------------------------------ prediction
    def _whitened_B(self) -> np.ndarray:
        """B = I + L⁻¹ S L⁻ᵀ (Q, Q), L = chol K_uu."""
        W = solve_triangular(self.Luu, self.S, lower=True, check_finite=False)
        B = solve_triangular(self.Luu, W.T, lower=True, check_finite=False)
        B = 0.5 * (B + B.T)
        B[np.diag_indices_from(B)] += 1.0
        return B

    def _factors(self):
        """(L_B, c, β) in the whitened form, built when first asked.

        B = I + L⁻¹ S L⁻ᵀ (L = chol K_uu) has the conditioning of the noise, not of K_uu;
        c = L_B⁻¹ L⁻¹ r, so mean(x) = (L_B⁻¹ L⁻¹ k_ux)ᵀ c, and β = L⁻ᵀ L_B⁻ᵀ c = A⁻¹ r.
        """
        if self._factor is None:
            Luu = self.Luu
            cB, _ = cholesky(self._whitened_B())
            LB = np.tril(cB)
            if not np.all(np.isfinite(LB)):
                raise LinAlgError('sparse posterior: B = I + L⁻¹ S L⁻ᵀ is not positive definite')
            c = solve_triangular(LB, solve_triangular(Luu, self.r, lower=True, check_finite=False),
                                 lower=True, check_finite=False)
            beta = solve_triangular(Luu, solve_triangular(LB, c, lower=True, trans='T', check_finite=False),
                                    lower=True, trans='T', check_finite=False)
            self._factor = (LB, c, beta)
        return self._factor

    @property
    def weights(self) -> np.ndarray:
        """β = A⁻¹ r (Q,): mean(x) = K_xu β."""
        return self._factors()[2]

    def _whitened(self, Z: np.ndarray):
        """Per output i at Z (n, D): a = L⁻¹ k_i(Z, u) and b = L_B⁻¹ a, each (m, Q, n)."""
        K = self.k_u(Z)
        m, n, Q = K.shape
        a = solve_triangular(self.Luu, K.reshape(m * n, Q).T, lower=True, check_finite=False)
        b = solve_triangular(self._factors()[0], a, lower=True, check_finite=False)
        return a.reshape(Q, m, n).transpose(1, 0, 2), b.reshape(Q, m, n).transpose(1, 0, 2)

    def predict(self, Z: np.ndarray, full_cov: bool = False):
        """Mean (n, m) and variance (n, m) or cross-covariance (n, m, m) of f at Z (n, D)."""
        Vu, VA = self._whitened(Z)
        mean = np.einsum('iqn,q->ni', VA, self._factors()[1])
        C0 = prior_cov(self.params)
        if full_cov:
            cov = (C0[None] - np.einsum('iqn,jqn->nij', Vu, Vu) + np.einsum('iqn,jqn->nij', VA, VA))
            return mean, cov
        var = np.diag(C0)[None] - np.einsum('iqn,iqn->ni', Vu, Vu) + np.einsum('iqn,iqn->ni', VA, VA)
        return mean, var

    def variance(self, i: int, Z: np.ndarray) -> np.ndarray:
        """The variance (n,) of output i alone at Z (n, D): ``predict``'s, with 1/m of its work."""
        a = solve_triangular(self.Luu, self.k_u.output(i, Z).T, lower=True, check_finite=False)
        b = solve_triangular(self._factors()[0], a, lower=True, check_finite=False)
        return prior_cov(self.params)[i, i] - np.einsum('qn,qn->n', a, a) + np.einsum('qn,qn->n', b, b)

    def cov(self, Za: np.ndarray, Zb: np.ndarray) -> np.ndarray:
        """Posterior covariance (m·n_a, m·n_b) between all outputs at Za and Zb, output-major."""
        m = self.m

        def flat(V):   # (m, Q, n) -> (Q, m·n)
            return V.transpose(1, 0, 2).reshape(V.shape[1], -1)
        Vua, VAa = self._whitened(Za)
        Vub, VAb = self._whitened(Zb)
        ta, tb = np.repeat(np.arange(m), Za.shape[0]), np.repeat(np.arange(m), Zb.shape[0])
        prior = cross_cov(self.params, np.tile(Za, (m, 1)), ta, np.tile(Zb, (m, 1)), tb)
        return prior - flat(Vua).T @ flat(Vub) + flat(VAa).T @ flat(VAb)

    def held_out_mean(self, X: np.ndarray, t: np.ndarray, y: np.ndarray, blocks) -> np.ndarray:
        """The mean (P,) at each pair of ``blocks`` from the statistics without that block.

        ``blocks``: index arrays into pairs X, t, y the statistics hold; each block's mean is the
        one ``remove`` of it would leave. Without block b, B_b = B − V Λ_b⁻¹ Vᵀ and
        L⁻¹ r_b = L⁻¹ r − V Λ_b⁻¹ y_b for V = L⁻¹ K_ub: O(Q³) per block. Pairs in no block are NaN.
        """
        B = self._whitened_B()
        Lr = solve_triangular(self.Luu, self.r, lower=True, check_finite=False)
        mean = np.full(y.shape, np.nan)
        for b in blocks:
            V = solve_triangular(self.Luu, self._kfu(X[b], t[b]).T, lower=True, check_finite=False)
            Vn = V / self.noise_var[t[b]]
            mean[b] = V.T @ solve(B - Vn @ V.T, Lr - Vn @ y[b], assume_a='pos', check_finite=False)
        return mean

    def mean_gradient(self, i: int, Z: np.ndarray) -> np.ndarray:
        """D mean_i / dz at each row of Z (n, D): ∂K_xu/∂x · β."""
        return mean_gradient(self.params, i, Z, self.Xu, self.tu, self.weights)
