"""The normalised process-convolution covariance for m outputs (docs/architecture.md §5).

A set of observations is a list of (input, output index) pairs: inputs ``X`` (P, D) and
output indices ``t`` (P,). Parameters are a dict of arrays (one "params dict"):
``v`` (m,) shared amplitudes, ``L`` (m, D) shared length scales, ``w`` (m,) independent
amplitudes, ``M`` (m, D) independent length scales, ``noise`` (m,) the noise std σ.

    C^U_ij(d) = v_i v_j Π_k sqrt(2 L_ik L_jk / S_ijk) exp(−Σ_k d_k² / S_ijk),  S_ijk = L_ik² + L_jk²
    C^V_ii(d) = w_i² exp(−½ Σ_k d_k² / M_ik²)
    K_ij(x, x') = C^U_ij(x − x') + δ_ij [C^V_ii(x − x') + σ_i² δ_xx']

Functions here compute the noise-free part; the noise is added where the model knows which
pairs are the same observation.
"""
import numpy as np

PARAM_KEYS = ('v', 'L', 'w', 'M', 'noise')


def sq_dist(Xa: np.ndarray, Xb: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances (n_a, n_b) by scipy's ``cdist``, imported at the first call.

    scipy.spatial is 0.2 s of the learner node's start-up (``python -X importtime``), whose
    first targets need no GP.
    """
    from scipy.spatial.distance import cdist
    return cdist(Xa, Xb, 'sqeuclidean')


def check_params(params, m: int, D: int) -> dict:
    """Validated float copies of a params dict for m outputs and D inputs.

    Raises ValueError naming the key when one is missing, has the wrong shape, is not finite
    or is negative (v may be zero: no shared source; L, M, noise must be positive).
    """
    if not isinstance(params, dict):
        raise ValueError(f'params must be a dict with keys {PARAM_KEYS}, got {type(params).__name__}')
    missing = [k for k in PARAM_KEYS if k not in params]
    if missing:
        raise ValueError(f'params is missing {missing}; expected keys {PARAM_KEYS}')
    shapes = {'v': (m,), 'L': (m, D), 'w': (m,), 'M': (m, D), 'noise': (m,)}
    out = {}
    for k in PARAM_KEYS:
        a = np.array(params[k], dtype=float)
        if a.shape != shapes[k]:
            raise ValueError(f'params[{k!r}] must have shape {shapes[k]}, got {a.shape}')
        if not np.all(np.isfinite(a)):
            raise ValueError(f'params[{k!r}] has non-finite values')
        if k in ('L', 'M', 'noise') and np.any(a <= 0):
            raise ValueError(f'params[{k!r}] must be positive')
        if k in ('v', 'w') and np.any(a < 0):
            raise ValueError(f'params[{k!r}] must be non-negative')
        out[k] = a
    return out


def shared_scale(L_i: np.ndarray, L_j: np.ndarray):
    """S = L_i² + L_j² (D,) and the normalising prefactor Π_k sqrt(2 L_ik L_jk / S_k) (scalar)."""
    S = L_i ** 2 + L_j ** 2
    return S, float(np.prod(np.sqrt(2.0 * L_i * L_j / S)))


def cov_block(p: dict, i: int, j: int, Xa: np.ndarray, Xb: np.ndarray) -> np.ndarray:
    """Noise-free K_ij(Xa, Xb): (n_a, n_b) for inputs Xa (n_a, D), Xb (n_b, D)."""
    K = np.zeros((Xa.shape[0], Xb.shape[0]))
    if p['v'][i] != 0.0 and p['v'][j] != 0.0:
        S, pref = shared_scale(p['L'][i], p['L'][j])
        r = np.sqrt(S)
        K += p['v'][i] * p['v'][j] * pref * np.exp(-sq_dist(Xa / r, Xb / r))
    if i == j and p['w'][i] != 0.0:
        Mi = p['M'][i]
        K += p['w'][i] ** 2 * np.exp(-0.5 * sq_dist(Xa / Mi, Xb / Mi))
    return K


def cross_cov(p: dict, Xa: np.ndarray, ta: np.ndarray, Xb: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """Noise-free covariance between pairs (Xa (P_a, D), ta (P_a,)) and (Xb, tb): (P_a, P_b)."""
    K = np.zeros((Xa.shape[0], Xb.shape[0]))
    m = p['v'].shape[0]
    rows = [np.flatnonzero(ta == i) for i in range(m)]
    cols = [np.flatnonzero(tb == j) for j in range(m)]
    for i in range(m):
        if rows[i].size == 0:
            continue
        for j in range(m):
            if cols[j].size == 0 or (i != j and (p['v'][i] == 0.0 or p['v'][j] == 0.0)):
                continue
            K[np.ix_(rows[i], cols[j])] = cov_block(p, i, j, Xa[rows[i]], Xb[cols[j]])
    return K


# Exponents are clipped here before exp: below about −708 numpy's exp leaves its fast path
# (measured 6–13× slower per element), and exp(−700) ≈ 1e-304 is nothing beside any σ². It is
# also the exponent of a covariance term at the columns it does not reach.
EXP_FLOOR = -700.0


def se_exponent_coeffs(X: np.ndarray, inv_s2: np.ndarray, log_c: np.ndarray) -> np.ndarray:
    """A (2D+1, P) with [z², z, 1] @ A = log_c_p − Σ_k inv_s2_pk (z_k − x_pk)² for each column p.

    X (P, D), inv_s2 (P, D), log_c (P,). Expanding the square turns squared-exponential
    covariances against all P columns, with a scale per column, into one GEMM.
    """
    return np.vstack([-inv_s2.T, 2.0 * (X * inv_s2).T, (log_c - np.sum(X * X * inv_s2, axis=1))[None]])


class TrainCovariance:
    """Noise-free covariances k_i(z, ·) against fixed training pairs (X (P, D), t (P,)).

    What prediction needs at many candidates. Built once per conditioning: per output i the
    exponent coefficients of its shared term (every column, scale S_i,t_p) and of its own term
    (output i's columns; the others get EXP_FLOOR). Evaluating then costs one GEMM and one exp
    per term, with no distance matrices and no scatter of blocks into place (cross_cov's cost).
    Values below exp(EXP_FLOOR) come out as exp(EXP_FLOOR), not 0.
    """

    def __init__(self, p: dict, X: np.ndarray, t: np.ndarray):
        m = p['v'].shape[0]
        P, D = X.shape
        self.P = P
        self.terms = []   # per output: coefficient matrices whose exps add up to k_i(z, ·)
        for i in range(m):
            terms = []
            inv, log_c = np.zeros((P, D)), np.full(P, EXP_FLOOR)
            for b in range(m):
                if p['v'][i] != 0.0 and p['v'][b] != 0.0:
                    S, pref = shared_scale(p['L'][i], p['L'][b])
                    inv[t == b], log_c[t == b] = 1.0 / S, np.log(p['v'][i] * p['v'][b] * pref)
            if np.any(log_c > EXP_FLOOR):
                terms.append(se_exponent_coeffs(X, inv, log_c))
            own = t == i
            if p['w'][i] != 0.0 and np.any(own):
                inv = np.where(own[:, None], 0.5 / p['M'][i] ** 2, 0.0)
                log_c = np.where(own, 2.0 * np.log(p['w'][i]), EXP_FLOOR)
                terms.append(se_exponent_coeffs(X, inv, log_c))
            self.terms.append(terms)

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        """(m, n, P): k_i(z, x_p) for output i, each row z of Z (n, D) and each training pair p."""
        n = Z.shape[0]
        F = np.hstack([Z * Z, Z, np.ones((n, 1))])
        K = np.zeros((len(self.terms), n, self.P))
        buf = np.empty((n, self.P))
        for Ki, terms in zip(K, self.terms, strict=True):
            self._fill(Ki, terms, F, buf)
        return K

    def output(self, i: int, Z: np.ndarray) -> np.ndarray:
        """(n, P): k_i(z, x_p) for output i alone, the same numbers as ``self(Z)[i]``."""
        n = Z.shape[0]
        F = np.hstack([Z * Z, Z, np.ones((n, 1))])
        Ki = np.zeros((n, self.P))
        self._fill(Ki, self.terms[i], F, np.empty((n, self.P)))
        return Ki

    @staticmethod
    def _fill(Ki: np.ndarray, terms: list, F: np.ndarray, buf: np.ndarray) -> None:
        for j, A in enumerate(terms):
            E = Ki if j == 0 else buf   # the first term is written in place, the rest added
            np.matmul(F, A, out=E)
            np.exp(np.maximum(E, EXP_FLOOR, out=E), out=E)
            if j:
                Ki += E


def prior_cov(p: dict) -> np.ndarray:
    """Noise-free prior cross-covariance of the m outputs at one input, K(x, x): (m, m)."""
    m = p['v'].shape[0]
    C = np.diag(p['w'] ** 2)
    for i in range(m):
        for j in range(m):
            C[i, j] += p['v'][i] * p['v'][j] * shared_scale(p['L'][i], p['L'][j])[1]
    return C


def mean_gradient(p: dict, i: int, Z: np.ndarray, X: np.ndarray, t: np.ndarray,
                  alpha: np.ndarray) -> np.ndarray:
    """d/dz of Σ_p K_i,t_p(z, x_p) α_p at each row of Z (n, D): (n, D).

    ∂C^U_ib/∂z_k = −2 (z_k − x_k)/S_ibk · C^U_ib,  ∂C^V_ii/∂z_k = −(z_k − x_k)/M_ik² · C^V_ii.
    The sum is taken over the differences z_n − x_p directly: the shortcut
    z_n Σ_p a_np − Σ_p a_np x_p cancels catastrophically when α is large (long length scales).
    """
    m = p['v'].shape[0]
    J = np.zeros_like(Z, dtype=float)
    for b in range(m):
        idx = np.flatnonzero(t == b)
        if idx.size == 0:
            continue
        Xb, ab = X[idx], alpha[idx]
        terms = []
        if p['v'][i] != 0.0 and p['v'][b] != 0.0:
            S, pref = shared_scale(p['L'][i], p['L'][b])
            r = np.sqrt(S)
            C = p['v'][i] * p['v'][b] * pref * np.exp(-sq_dist(Z / r, Xb / r))
            terms.append((C, 2.0 / S))
        if b == i and p['w'][i] != 0.0:
            Mi = p['M'][i]
            C = p['w'][i] ** 2 * np.exp(-0.5 * sq_dist(Z / Mi, Xb / Mi))
            terms.append((C, 1.0 / Mi ** 2))
        if terms:
            diff = Z[:, None, :] - Xb[None, :, :]
        for C, scale in terms:
            J -= scale * np.einsum('np,npd->nd', C * ab, diff)
    return J
