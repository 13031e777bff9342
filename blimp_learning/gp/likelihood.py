"""Log marginal likelihood of the process-convolution MOGP and its analytic gradient.

∂ log p(y)/∂θ = ½ tr((α αᵀ − K⁻¹) ∂K/∂θ) (DESIGN.md section 4; docs notes/mogp-math.md 1.4),
with θ the logs of v, L, w, M, σ. The squared differences per input dimension between the
training pairs are computed once per data set, so one evaluation costs a kernel assembly
(two matrix-vector products per block), one Cholesky, one ``potri`` inverse and one
contraction per block.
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
        # Squared differences per dimension, (n_a·n_b, D), lower block triangle only (a ≥ b).
        self.d2 = {}
        for a in range(m):
            for b in (range(a + 1) if coupled else (a,)):
                Xa, Xb = self.X[self.sl[a]], self.X[self.sl[b]]
                self.d2[a, b] = ((Xa[:, None, :] - Xb[None, :, :]) ** 2).reshape(-1, self.D)

    def _assemble(self, p: dict):
        """K's lower block triangle (N, N) and the kernel blocks needed for the gradient."""
        m, N, sl = self.m, self.N, self.sl
        # Coupled: every lower block is written; independent: off-diagonal blocks stay zero.
        K = np.empty((N, N)) if self.coupled else np.zeros((N, N))
        parts = {}
        for a in range(m):
            na = self.n[a]
            inv = np.empty((self.D, 2))
            inv[:, 0] = 0.5 / p['L'][a] ** 2
            inv[:, 1] = 0.5 / p['M'][a] ** 2
            E = self.d2[a, a] @ inv
            CV = (p['w'][a] ** 2) * np.exp(-E[:, 1]).reshape(na, na)
            if self.coupled:
                CU = (p['v'][a] ** 2) * np.exp(-E[:, 0]).reshape(na, na)
                K[sl[a], sl[a]] = CU + CV
            else:
                CU = None
                K[sl[a], sl[a]] = CV
            K[sl[a], sl[a]].flat[::na + 1] += p['noise'][a] ** 2 + self.jitter
            parts[a, a] = (CU, CV)
            if not self.coupled:
                continue
            for b in range(a):
                S, pref = shared_scale(p['L'][a], p['L'][b])
                CU = (p['v'][a] * p['v'][b] * pref) * np.exp(-(self.d2[a, b] @ (1.0 / S)))
                CU = CU.reshape(na, self.n[b])
                K[sl[a], sl[b]] = CU
                parts[a, b] = (CU, S)
        return K, parts

    def __call__(self, theta: np.ndarray, eval_gradient: bool = False):
        """The value log p(y | θ), or (log p, ∂ log p/∂θ) when eval_gradient."""
        p = self.layout.unpack(theta)
        K, parts = self._assemble(p)
        c, self.extra_jitter = cholesky(K)
        alpha, info = lapack.dpotrs(c, self.y, lower=1)
        diag = np.diag(c)
        lml = -0.5 * float(self.y @ alpha) - float(np.sum(np.log(diag))) - 0.5 * self.N * LOG_2PI
        if not eval_gradient:
            return lml
        Kinv, info = lapack.dpotri(c, lower=1)
        if info != 0:
            raise LinAlgError('potri failed')
        return lml, self._gradient(p, parts, alpha, Kinv)

    def _gradient(self, p, parts, alpha, Kinv):
        """½ tr(W ∂K/∂θ), W = ααᵀ − K⁻¹, block by block (Kinv: lower triangle valid)."""
        m, sl = self.m, self.sl
        g = {k: np.zeros_like(p[k]) for k in ('v', 'L', 'w', 'M', 'noise')}
        for a in range(m):
            aa = alpha[sl[a]]
            Ki = np.tril(Kinv[sl[a], sl[a]])
            Ki += np.tril(Ki, -1).T
            W = np.outer(aa, aa) - Ki
            CU, CV = parts[a, a]
            GV = (W * CV).ravel()
            g['w'][a] = GV.sum()
            g['M'][a] = 0.5 * (GV @ self.d2[a, a]) / p['M'][a] ** 2
            g['noise'][a] = p['noise'][a] ** 2 * np.trace(W)
            if CU is None:
                continue
            GU = (W * CU).ravel()
            g['v'][a] += GU.sum()
            g['L'][a] += 0.5 * (GU @ self.d2[a, a]) / p['L'][a] ** 2
            for b in range(a):
                CU, S = parts[a, b]
                W = np.outer(aa, alpha[sl[b]]) - Kinv[sl[a], sl[b]]
                G = (W * CU).ravel()
                sG, T = G.sum(), G @ self.d2[a, b]
                g['v'][a] += sG
                g['v'][b] += sG
                for i in (a, b):
                    L2 = p['L'][i] ** 2
                    g['L'][i] += 0.5 * (1.0 - 2.0 * L2 / S) * sG + (2.0 * L2 / S ** 2) * T
        return self.layout.pack_grad(g)
