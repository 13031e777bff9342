"""Axis-aligned state-action boxes: where candidate and test points of an experiment come from."""
from typing import Sequence

import numpy as np


class Box:
    """The box ``low <= x <= high`` over x = [s, a] (states first, then actions).

    ``names`` label the columns; the first ``n_states`` are states.
    """

    def __init__(self, low: Sequence[float], high: Sequence[float], names: Sequence[str], n_states: int):
        self.low = np.asarray(low, dtype=float)
        self.high = np.asarray(high, dtype=float)
        self.names = tuple(names)
        self.n_states = int(n_states)
        if self.low.shape != self.high.shape or self.low.ndim != 1 or len(self.names) != self.low.size:
            raise ValueError(f'box: low {self.low.shape}, high {self.high.shape} and '
                             f'{len(self.names)} names must agree')
        if not np.all(self.low <= self.high):
            raise ValueError('box: low must not exceed high')
        if not 0 < self.n_states < self.low.size:
            raise ValueError(f'box: n_states {self.n_states} must be in (0, {self.low.size})')

    @property
    def dim(self) -> int:
        """D = n_states + n_actions."""
        return self.low.size

    @property
    def n_actions(self) -> int:
        """Number of action columns."""
        return self.dim - self.n_states

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, D) state-action points drawn uniformly from the box."""
        return rng.uniform(self.low, self.high, size=(int(n), self.dim))

    def grid(self, per_dim: int) -> np.ndarray:
        """(per_dim**D, D) equally spaced points, edges included (the paper's MOGP-B points)."""
        axes = [np.linspace(lo, hi, int(per_dim)) for lo, hi in zip(self.low, self.high, strict=True)]
        return np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, self.dim)

    def split(self, X) -> tuple:
        """(S, A) columns of state-action rows X (..., D)."""
        X = np.asarray(X, dtype=float)
        return X[..., :self.n_states], X[..., self.n_states:]

    def contains(self, X, tol: float = 0.0) -> np.ndarray:
        """Boolean per row of X (..., D): inside the box, widened by ``tol`` on every side."""
        X = np.asarray(X, dtype=float)
        return np.all((X >= self.low - tol) & (X <= self.high + tol), axis=-1)

    def __repr__(self) -> str:
        rows = zip(self.names, self.low, self.high, strict=True)
        ranges = ', '.join(f'{n}∈[{lo:g}, {hi:g}]' for n, lo, hi in rows)
        return f'Box({ranges})'
