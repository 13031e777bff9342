"""A learned discrete dynamics model s' = f(s, a) on a MOGP over x = [s, a] (docs/architecture.md §5).

target='next' learns s' itself (the paper); target='delta' learns s' − s. Delta is the default:
on the paper-preset blimp it learns faster (figures in bench/bench_gp.py).
"""
import numpy as np

from .mogp import MOGP

TARGETS = ('next', 'delta')
DEFAULT_TARGET = 'delta'


class DynamicsModel:
    """s' ≈ f(s, a) with n_state outputs over D = n_state + n_action inputs.

    gp_kwargs go to :class:`MOGP` (normalize, coupled, restarts, seed, noise_floor, ...).
    The fitted GP is ``gp``; its outputs are s' (next) or s' − s (delta).
    """

    def __init__(self, n_state: int = 2, n_action: int = 1, target: str = DEFAULT_TARGET, **gp_kwargs):
        if target not in TARGETS:
            raise ValueError(f'target must be one of {TARGETS}, got {target!r}')
        self.n_state, self.n_action, self.target = int(n_state), int(n_action), target
        self.gp = MOGP(n_outputs=self.n_state, **gp_kwargs)

    def _split(self, S, A, S_next=None):
        """Inputs X (N, n+m) and GP targets (N, n), validated."""
        S = np.atleast_2d(np.asarray(S, dtype=float))
        A = np.asarray(A, dtype=float)
        A = A.reshape(-1, 1) if A.ndim == 1 and self.n_action == 1 else np.atleast_2d(A)
        if S.ndim != 2 or S.shape[1] != self.n_state:
            raise ValueError(f'S must have shape (N, {self.n_state}), got {S.shape}')
        if A.shape != (S.shape[0], self.n_action):
            raise ValueError(f'A must have shape ({S.shape[0]}, {self.n_action}), got {A.shape}')
        X = np.hstack([S, A])
        if S_next is None:
            return X, None
        S_next = np.atleast_2d(np.asarray(S_next, dtype=float))
        if S_next.shape != S.shape:
            raise ValueError(f'S_next must have shape {S.shape} like S, got {S_next.shape}')
        return X, (S_next - S if self.target == 'delta' else S_next)

    def fit(self, S, A, S_next, **fit_kwargs) -> 'DynamicsModel':
        """Fit to transitions S (N, n), A (N, m) → S_next (N, n) (NaN = not observed)."""
        self.gp.fit(*self._split(S, A, S_next), **fit_kwargs)
        return self

    def add(self, S, A, S_next) -> 'DynamicsModel':
        """Condition on more transitions without refitting hyperparameters."""
        self.gp.add(*self._split(S, A, S_next))
        return self

    def condition(self, S, A, S_next, inducing=None) -> 'DynamicsModel':
        """Condition on transitions, hyperparameters fixed: exactly, or through ``inducing`` (M, n+m)."""
        X, Y = self._split(S, A, S_next)
        if inducing is None:
            self.gp.fit(X, Y, optimize=False)
        else:
            self.gp.condition_sparse(inducing, X, Y)
        return self

    def forget(self, S, A, S_next) -> 'DynamicsModel':
        """Remove transitions from the sparse posterior (``MOGP.forget``)."""
        self.gp.forget(*self._split(S, A, S_next))
        return self

    def set_inducing(self, inducing, S, A, S_next) -> 'DynamicsModel':
        """Move the sparse posterior's inducing inputs; S, A, S_next: the transitions it holds."""
        self.gp.set_inducing(inducing, *self._split(S, A, S_next))
        return self

    def predict(self, s, a, full_cov: bool = False):
        """Mean and variance of s' at (s, a): (n, n_state) each, or (n_state,) for one point.

        full_cov=True gives the (n, n_state, n_state) cross-covariance (s is known, so the
        variance of s' equals that of s' − s).
        """
        single = np.ndim(s) == 1
        X, _ = self._split(s, a)
        mean, var = self.gp.predict(X, full_cov=full_cov)
        if self.target == 'delta':
            mean = mean + X[:, :self.n_state]
        return (mean[0], var[0]) if single else (mean, var)

    def linearize(self, s, a):
        """(A, B, f) of s' ≈ f + A (s − s*) + B (a − a*) at one point (s*, a*).

        A = ∂s'/∂s (n, n), B = ∂s'/∂a (n, m), f = predicted s' (n,); for delta targets
        A = I + ∂μ/∂s.
        """
        X, _ = self._split(np.asarray(s, dtype=float).reshape(1, -1),
                           np.asarray(a, dtype=float).reshape(1, -1))
        J = self.gp.jacobian(X[0])
        A, B = J[:, :self.n_state].copy(), J[:, self.n_state:].copy()
        f = self.gp.predict(X)[0][0]
        if self.target == 'delta':
            A += np.eye(self.n_state)
            f = f + X[0, :self.n_state]
        return A, B, f
