"""Log marginal likelihood of the process-convolution MOGP and its analytic gradient.

∂ log p(y)/∂θ = ½ tr((α αᵀ − K⁻¹) ∂K/∂θ) (docs/architecture.md §5),
with θ the logs of v, L, w, M, σ. The squared differences per input dimension between the
training pairs are computed once per data set, so one evaluation costs a kernel assembly
(one small matrix product and one exp per block), one Cholesky, one ``potri`` inverse and one
contraction per block. The Cholesky and ``potri`` are more than half of it (at m=2, n=100 per
output, ~0.55 of ~1.0 ms CPU): the rest is a fixed number of whole-block numpy operations on
reused arrays, no per-parameter dK.
"""
import numpy as np
from scipy.linalg import LinAlgError, lapack

from .kernel import shared_scale
from .linalg import cholesky

LOG_2PI = float(np.log(2.0 * np.pi))


class Layout:
    """Map between a params dict and the free log-parameter vector θ.

    Coupled: θ = [log v (m), log L (m·D), log w (m), log M (m·D), log σ (m)], m(2D+3) entries.
    Independent (coupled=False): θ = [log w, log M, log σ]; v is fixed at 0 and L mirrors M.
    """

    def __init__(self, m: int, D: int, coupled: bool):
        self.m, self.D, self.coupled = m, D, coupled
        blocks = [('w', m), ('M', m * D), ('noise', m)]
        if coupled:
            blocks = [('v', m), ('L', m * D)] + blocks
        self.slices, start = {}, 0
        for name, size in blocks:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start

    def pack(self, p: dict) -> np.ndarray:
        """θ (size,) of a params dict (positive entries)."""
        theta = np.empty(self.size)
        for name, sl in self.slices.items():
            theta[sl] = np.log(np.ravel(p[name]))
        return theta

    def unpack(self, theta: np.ndarray) -> dict:
        """Params dict of θ."""
        m, D = self.m, self.D
        e = {name: np.exp(theta[sl]) for name, sl in self.slices.items()}
        M = e['M'].reshape(m, D)
        if self.coupled:
            v, L = e['v'], e['L'].reshape(m, D)
        else:
            v, L = np.zeros(m), M.copy()
        return {'v': v, 'L': L, 'w': e['w'], 'M': M, 'noise': e['noise']}

    def pack_grad(self, g: dict) -> np.ndarray:
        """Gradient dict (same keys as params) as a vector in θ's order."""
        out = np.empty(self.size)
        for name, sl in self.slices.items():
            out[sl] = np.ravel(g[name])
        return out


class MarginalLikelihood:
    """log p(y | θ) for pairs (X (P, D), t (P,), y (P,)) of m outputs, with its gradient.

    Call with θ in the :class:`Layout` of (m, D, coupled); returns the value, or
    (value, gradient) with ``eval_gradient=True``. ``jitter`` is added to K's diagonal
    (escalated for one call when the Cholesky fails: the extra amount is ``self.extra_jitter``).
    Work arrays are allocated once and reused by every call (one object, one thread).
    """

    def __init__(self, X: np.ndarray, t: np.ndarray, y: np.ndarray, m: int, coupled: bool,
                 jitter: float = 0.0):
        order = np.argsort(t, kind='stable')
        self.X, self.t, self.y = X[order], t[order], y[order]
        self.m, self.D, self.N = m, X.shape[1], X.shape[0]
        self.layout = Layout(m, self.D, coupled)
        self.coupled, self.jitter, self.extra_jitter = coupled, jitter, 0.0
        counts = np.bincount(self.t, minlength=m)
        edges = np.concatenate([[0], np.cumsum(counts)])
        self.sl = [slice(edges[a], edges[a + 1]) for a in range(m)]
        self.n = counts
        # Squared differences per dimension plus a row of ones, (D + 1, n_a·n_b), lower block
        # triangle only (a ≥ b). With [1/(2L²), −log v²] as the row vector, one product gives the
        # exponent of v² exp(−Σ d²/(2L²)); in the gradient, the ones row gives the block sum.
        # Outputs observed at the same inputs (the usual case) share one array: a smaller
        # working set per evaluation.
        self.d2, seen = {}, []
        for a in range(m):
            for b in (range(a + 1) if coupled else (a,)):
                Xa, Xb = self.X[self.sl[a]], self.X[self.sl[b]]
                same = [d for (xa, xb, d) in seen if np.array_equal(xa, Xa) and np.array_equal(xb, Xb)]
                if same:
                    self.d2[a, b] = same[0]
                    continue
                d2 = np.ones((self.D + 1, self.n[a] * self.n[b]))
                d2[:self.D] = ((Xa[:, None, :] - Xb[None, :, :]) ** 2).reshape(-1, self.D).T
                self.d2[a, b] = d2
                seen.append((Xa, Xb, d2))
        # A sum over a symmetric diagonal block from its lower triangle: weight 2 below the
        # diagonal, 1 on it, 0 above (where potri leaves K's upper triangle, not K⁻¹'s).
        self.wd2 = {}
        for a in range(m):
            same = [b for b in range(a) if self.d2[b, b] is self.d2[a, a]]
            self.wd2[a] = self.wd2[same[0]] if same else \
                self.d2[a, a] * (2.0 * np.tri(self.n[a], k=-1) + np.eye(self.n[a])).ravel()
        self.diag = np.arange(self.N)
        rows = 2 if coupled else 1
        # Fortran order, so LAPACK factors and inverts in place. Blocks above the diagonal
        # are never written: zero (the independent model's K; finite for the weights above).
        self._K = np.zeros((self.N, self.N), order='F')
        self._C = np.zeros((self.N, self.N), order='F')
        self._E = {a: np.empty((rows, self.n[a] ** 2)) for a in range(m)}
        self._CU = {(a, b): np.empty(self.n[a] * self.n[b]) for a in range(m) for b in range(a)} \
            if coupled else {}

    def _assemble(self, p: dict):
        """K's lower block triangle (N, N) and the kernel blocks needed for the gradient.

        Diagonal blocks are written whole (so K⁻¹'s unused upper part stays finite).
        """
        m, sl, D = self.m, self.sl, self.D
        K = self._K
        parts = {}
        rows = 2 if self.coupled else 1
        for a in range(m):
            na = self.n[a]
            coef = np.empty((rows, D + 1))
            coef[-1, :D] = 0.5 / p['M'][a] ** 2          # last row: independent source
            coef[-1, D] = -2.0 * np.log(p['w'][a])
            if self.coupled:
                coef[0, :D] = 0.5 / p['L'][a] ** 2       # first row: shared source
                coef[0, D] = -2.0 * np.log(p['v'][a])
            E = self._E[a]
            np.matmul(coef, self.d2[a, a], out=E)
            np.negative(E, out=E)
            np.exp(E, out=E)                              # (rows, n_a²): [C^U;] C^V
            if self.coupled:
                np.add(E[0].reshape(na, na), E[1].reshape(na, na), out=K[sl[a], sl[a]])
            else:
                K[sl[a], sl[a]] = E[0].reshape(na, na)
            parts[a, a] = E
            if not self.coupled:
                continue
            for b in range(a):
                S, pref = shared_scale(p['L'][a], p['L'][b])
                coef = np.empty(D + 1)
                coef[:D] = 1.0 / S
                coef[D] = -np.log(p['v'][a] * p['v'][b] * pref)
                CU = self._CU[a, b]
                np.matmul(coef, self.d2[a, b], out=CU)
                np.negative(CU, out=CU)
                np.exp(CU, out=CU)
                K[sl[a], sl[b]] = CU.reshape(na, self.n[b])
                parts[a, b] = (CU, S)
        K[self.diag, self.diag] += p['noise'][self.t] ** 2 + self.jitter
        return K, parts

    def __call__(self, theta: np.ndarray, eval_gradient: bool = False):
        """The value log p(y | θ), or (log p, ∂ log p/∂θ) when eval_gradient."""
        p = self.layout.unpack(theta)
        K, parts = self._assemble(p)
        np.copyto(self._C, K)
        c, info = lapack.dpotrf(self._C, lower=1, clean=0, overwrite_a=1)
        self.extra_jitter = 0.0
        if info != 0 or not np.isfinite(np.sum(np.diagonal(c))):
            c, self.extra_jitter = cholesky(K)           # escalates jitter, or raises
        alpha, info = lapack.dpotrs(c, self.y, lower=1)
        lml = (-0.5 * float(self.y @ alpha) - float(np.sum(np.log(np.diagonal(c))))
               - 0.5 * self.N * LOG_2PI)
        if not eval_gradient:
            return lml
        Kinv, info = lapack.dpotri(c, lower=1, overwrite_c=1)
        if info != 0:
            raise LinAlgError('potri failed')
        return lml, self._gradient(p, parts, alpha, Kinv)

    def _gradient(self, p, parts, alpha, Kinv):
        """½ tr(W ∂K/∂θ), W = ααᵀ − K⁻¹, block by block (Kinv: lower triangle valid)."""
        m, sl, coupled, D = self.m, self.sl, self.coupled, self.D
        g = {k: np.zeros_like(p[k]) for k in ('v', 'L', 'w', 'M', 'noise')}
        for a in range(m):
            aa = alpha[sl[a]]
            Ki = Kinv[sl[a], sl[a]]
            W = np.subtract(aa[:, None] * aa[None, :], Ki)
            G = parts[a, a] * W.ravel()                   # (rows, n_a²)
            R = self.wd2[a] @ G.T                         # (D + 1, rows): Σ d² G per dim, Σ G
            g['w'][a] = R[D, -1]
            g['M'][a] = 0.5 * R[:D, -1] / p['M'][a] ** 2
            g['noise'][a] = p['noise'][a] ** 2 * (float(aa @ aa) - float(np.trace(Ki)))
            if not coupled:
                continue
            g['v'][a] += R[D, 0]
            g['L'][a] += 0.5 * R[:D, 0] / p['L'][a] ** 2
            for b in range(a):
                CU, S = parts[a, b]
                Wab = np.subtract(aa[:, None] * alpha[sl[b]][None, :], Kinv[sl[a], sl[b]]).ravel()
                Wab *= CU
                R = self.d2[a, b] @ Wab
                sG, T = R[D], R[:D]
                g['v'][a] += sG
                g['v'][b] += sG
                for i in (a, b):
                    L2 = p['L'][i] ** 2
                    g['L'][i] += 0.5 * (1.0 - 2.0 * L2 / S) * sG + (2.0 * L2 / S ** 2) * T
        return self.layout.pack_grad(g)
