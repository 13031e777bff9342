"""The active set: which transitions the hyperparameters are fitted on (docs/architecture.md §6).

Distances are box-scaled: each dimension divided by its box side, so h, ḣ and a count alike.
"""
from typing import List, Optional

import numpy as np


def box_scaled(X: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Rows X (N, D) in units of the box [lo, hi]: 0 at lo, 1 at hi."""
    return (np.asarray(X, dtype=float) - lo) / (hi - lo)


def is_member(active: list, tr) -> bool:
    """Whether the transition ``tr`` itself (not an equal one) is in ``active``."""
    return any(tr is a for a in active)


def admit(active: list, tr, max_active: int, lo: np.ndarray, hi: np.ndarray) -> str:
    """Add tr to ``active`` (in place); at max_active drop the older member of the closest pair.

    'added', 'replaced' (a member made room) or 'member' (tr is one already: nothing changes;
    the closest transition to a target may have been admitted for coverage before).
    """
    if is_member(active, tr):
        return 'member'
    active.append(tr)
    if len(active) <= max_active:
        return 'added'
    X = box_scaled([a.x for a in active], lo, hi)
    D = np.linalg.norm(X[:, None] - X[None], axis=2)
    D[np.diag_indices_from(D)] = np.inf
    i, j = np.unravel_index(int(np.argmin(D)), D.shape)
    del active[i if active[i].t <= active[j].t else j]
    return 'replaced'


def farthest_new(candidates, active: list, lo: np.ndarray, hi: np.ndarray) -> Optional[object]:
    """Of ``candidates`` not in ``active``, the one farthest from it (the newest if it is empty)."""
    fresh = [tr for tr in candidates if not is_member(active, tr)]
    if not fresh:
        return None
    if not active:
        return fresh[-1]
    d = np.min(np.linalg.norm(box_scaled([tr.x for tr in fresh], lo, hi)[:, None]
                              - box_scaled([a.x for a in active], lo, hi)[None], axis=2), axis=1)
    return fresh[int(np.argmax(d))]


def spread(X: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: int) -> np.ndarray:
    """K of the distinct rows of X, spread out over the box: the inducing inputs (§5).

    Farthest-point order from the row nearest the box centre (box-scaled distances), so a row
    joining or leaving changes few of them: ``set_inducing`` then recomputes only those.
    """
    X = np.unique(X, axis=0)
    if len(X) <= k:
        return X
    C = box_scaled(X, lo, hi)
    picked: List[int] = [int(np.argmin(np.sum((C - 0.5) ** 2, axis=1)))]
    d = np.sum((C - C[picked[0]]) ** 2, axis=1)
    while len(picked) < k:
        q = int(np.argmax(d))
        picked.append(q)
        d = np.minimum(d, np.sum((C - C[q]) ** 2, axis=1))
    return X[np.sort(picked)]


def keep_since(active: list, recent: list, n_min: int, keep: int) -> list:
    """After a change: the members flown since ``recent[0]``, topped up to n_min from ``recent``.

    The top-up takes every (keep // n_min)-th of the ``recent`` transitions (the newest ``keep``
    flown), so the kept set spreads over the time since the change.
    """
    kept = [tr for tr in active if tr.t >= recent[0].t]
    for tr in recent[::max(1, keep // n_min)]:
        if len(kept) >= n_min:
            break
        if not is_member(kept, tr):
            kept.append(tr)
    return kept
