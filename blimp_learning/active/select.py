"""Selection rules: which candidate state-actions to observe next (docs/architecture.md §5; paper §IV).

Every rule returns indices into ``candidates`` (n, D). Greedy batches (k > 1) condition on the
points already picked — each pick is treated as a noisy observation of all m outputs, as a
transition observes the whole next state — with rank-m updates of the posterior covariance,
never a refit.

Rules
-----
paper   the paper's: the argmax of Δ_i(x) for each output i in turn (m points per round).
joint   argmax of ½ log det(I + Σ_x Σ_n⁻¹) (the paper's future work).
alc     Cohn's active learning: the largest reduction of the noise-scaled posterior variance,
        summed over a reference subset of the candidates.
mi      Krause, Singh & Guestrin (2008): the largest mutual information between x and the
        reference set, ½ log det(Σ_x|A + Σ_n) − ½ log det(Σ_x|A∪R + Σ_n).
random  uniformly at random.
grid    space filling: the candidate farthest (box-scaled, max-min) from the training inputs and
        the points already picked; on a lattice of candidates (``grid_design``) this is the
        equally spaced grid baseline.
"""
from typing import Optional

import numpy as np
from scipy.linalg import solve_triangular

from .gain import gp_of, joint_gain

RULES = ('paper', 'joint', 'alc', 'mi', 'random', 'grid')
# Measured across systems (docs/results/offline_rules/summary.md: paper blimp, cart-pole, held-out
# heave model, 20 seeds, Δ targets, 20/40/final points): ALC is the only rule never significantly
# worse than random points (0 of 24 comparisons; geometric-mean error ratio 0.83). MI, best on the
# paper blimp alone (0.74), is 1.3–20× random on the cart-pole's x and ẋ at 40 and 48 points.
DEFAULT_RULE = 'alc'
DEFAULT_REF_SIZE = 200


class _Posterior:
    """Posterior covariances of the candidates (and a reference set) under greedy picks.

    C(a, b | picks) = C(a, b) − Σ_q G_q(a) G_q(b)ᵀ with G_q(·) = C(·, x_q | earlier picks) L_q⁻ᵀ
    and L_q L_qᵀ = Σ_{x_q} + Σ_n: one rank-m update per pick.
    """

    def __init__(self, gp, candidates: np.ndarray, ref: Optional[np.ndarray] = None):
        self.gp, self.cand, self.ref = gp, candidates, ref
        self.noise = np.diag(gp.noise_var)
        _, self.cov = gp.predict(candidates, full_cov=True)            # (n, m, m)
        self.G_cand = []
        if ref is not None:
            self.C_rc = gp.posterior_cov(ref, candidates)               # (r, m, n, m)
            self.C_rr = gp.posterior_cov(ref)                           # (r, m, r, m)

    def pick(self, q: int) -> None:
        """Condition on a noisy observation of all outputs at candidate q."""
        xq = self.cand[q:q + 1]
        c = self.gp.posterior_cov(self.cand, xq)[:, :, 0, :]             # (n, m, m)
        for Gc in self.G_cand:
            c = c - Gc @ Gc[q].T
        Lq = np.linalg.cholesky(self.cov[q] + self.noise)
        Gc = np.linalg.solve(Lq, c.transpose(0, 2, 1)).transpose(0, 2, 1)   # c Lq⁻ᵀ
        self.cov = self.cov - Gc @ Gc.transpose(0, 2, 1)
        self.G_cand.append(Gc)
        if self.ref is not None:
            cr = self.C_rc[:, :, q, :]                                   # (r, m, m), current
            Gr = np.linalg.solve(Lq, cr.transpose(0, 2, 1)).transpose(0, 2, 1)
            self.C_rc = self.C_rc - np.einsum('rij,ckj->rick', Gr, Gc)
            self.C_rr = self.C_rr - np.einsum('rij,skj->risk', Gr, Gr)

    def alc(self) -> np.ndarray:
        """Σ_r Σ_i [C_rx (Σ_x + Σ_n)⁻¹ C_xr]_ii / σ_i² for every candidate x: (n,)."""
        Sinv = np.linalg.inv(self.cov + self.noise)                       # (n, m, m)
        w = 1.0 / np.diag(self.noise)
        return np.einsum('ricj,cjk,rick,i->c', self.C_rc, Sinv, self.C_rc, w, optimize=True)

    def mutual_information(self) -> np.ndarray:
        """½ log det(Σ_x + Σ_n) − ½ log det(Σ_x|R + Σ_n) for every candidate x: (n,)."""
        r, m = self.C_rr.shape[:2]
        K = self.C_rr.reshape(r * m, r * m) + np.kron(np.eye(r), self.noise)
        C = self.C_rc.reshape(r * m, -1)                                  # (r·m, n·m)
        Lk = np.linalg.cholesky(K)
        V = solve_triangular(Lk, C, lower=True, check_finite=False).reshape(r * m, -1, m)   # (r·m, n, m)
        explained = np.einsum('pci,pcj->cij', V, V)
        before = np.linalg.slogdet(self.cov + self.noise)[1]
        after = np.linalg.slogdet(self.cov - explained + self.noise)[1]
        return 0.5 * (before - after)


def reference_size(n: int, ref_size: int = DEFAULT_REF_SIZE) -> int:
    """How many of n candidates alc and mi hold out as their reference set (never picked)."""
    return min(ref_size, max(1, n // 2))


def candidates_needed(rule: Optional[str], k: int, ref_size: int = DEFAULT_REF_SIZE) -> int:
    """The fewest candidates ``select`` picks k from by ``rule`` (alc, mi: besides the reference set)."""
    if (DEFAULT_RULE if rule is None else rule) not in ('alc', 'mi') or k < 1:
        return k
    # n − reference_size(n) ≥ k: ceil(n/2) ≥ k below 2·ref_size candidates, n − ref_size ≥ k above.
    return max(2, 2 * k - 1) if k <= ref_size else k + ref_size


def _scaled(X: np.ndarray, lo: np.ndarray, span: np.ndarray) -> np.ndarray:
    return (X - lo) / span


def _grid_pick(gp, candidates: np.ndarray, k: int) -> np.ndarray:
    lo, hi = candidates.min(axis=0), candidates.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    C = _scaled(candidates, lo, span)
    taken = _scaled(gp.X_, lo, span) if gp.is_fitted else np.empty((0, C.shape[1]))
    d = np.full(len(C), np.inf)
    for row in taken:
        d = np.minimum(d, np.max(np.abs(C - row), axis=1))
    picked = []
    for _ in range(k):
        q = int(np.argmax(d))
        picked.append(q)
        d = np.minimum(d, np.max(np.abs(C - C[q]), axis=1))
        d[q] = -np.inf
    return np.array(picked)


def select(model, candidates, k: int = 1, rule: Optional[str] = None, rng=None,
           return_gains: bool = False, ref_size: int = DEFAULT_REF_SIZE):
    """Indices (k,) of the candidates (n, D) to observe next, by ``rule`` (None = ``DEFAULT_RULE``, alc).

    ``return_gains`` also returns the score of each pick at the time it was picked (for the
    stop rule: in nats for paper, joint and mi; a variance reduction for alc; 0 for the
    baselines). ``rng`` (a numpy Generator or seed) drives the random rule and the reference
    subset of alc and mi.
    """
    rule = DEFAULT_RULE if rule is None else rule
    if rule not in RULES:
        raise ValueError(f'rule must be one of {RULES} or None, got {rule!r}')
    candidates = np.asarray(candidates, dtype=float)
    n = len(candidates)
    if candidates.ndim != 2 or n == 0:
        raise ValueError(f'candidates must be a non-empty (n, D) array, got shape {candidates.shape}')
    if not 1 <= k <= n:
        raise ValueError(f'k must be in [1, {n}], got {k}')
    if n < candidates_needed(rule, k, ref_size):
        raise ValueError(f'rule {rule} picks {k} besides its reference set: needs at least '
                         f'{candidates_needed(rule, k, ref_size)} candidates, got {n}')
    rng = np.random.default_rng(rng)
    gp = gp_of(model)
    if rule == 'random':
        idx = rng.choice(n, size=k, replace=False)
        return (idx, np.zeros(k)) if return_gains else idx
    if rule == 'grid':
        idx = _grid_pick(gp, candidates, k)
        return (idx, np.zeros(k)) if return_gains else idx

    allowed = np.ones(n, dtype=bool)
    ref = None
    if rule in ('alc', 'mi'):
        r = reference_size(n, ref_size)
        ref_idx = rng.choice(n, size=r, replace=False)
        allowed[ref_idx] = False          # a reference point would explain itself
        ref = candidates[ref_idx]
    post = _Posterior(gp, candidates, ref)
    m = gp.n_outputs
    picked, gains = [], []
    for j in range(k):
        if rule == 'paper':
            i = j % m
            score = 0.5 * np.log1p(post.cov[:, i, i] / gp.noise_var[i])
        elif rule == 'joint':
            score = joint_gain(post.cov, gp.noise_var)
        elif rule == 'alc':
            score = post.alc()
        else:
            score = post.mutual_information()
        score = np.where(allowed, score, -np.inf)
        q = int(np.argmax(score))
        picked.append(q)
        gains.append(float(score[q]))
        allowed[q] = False
        if j + 1 < k:
            post.pick(q)
    idx = np.array(picked)
    return (idx, np.array(gains)) if return_gains else idx


def grid_design(lo, hi, n: int) -> np.ndarray:
    """An equally spaced lattice over the box [lo, hi] with q points per side, q^D ≥ n."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    D = lo.size
    q = max(2, int(np.ceil(n ** (1.0 / D) - 1e-9)))
    axes = [np.linspace(lo[d], hi[d], q) for d in range(D)]
    return np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, D)
