"""A learned discrete dynamics model s' = f(s, a) on a MOGP over x = [s, a] (docs/architecture.md §5).

The model's output is s' itself (``output='next'``, the paper) or its change s' − s
(``output='delta'``; the default: on the paper-preset blimp it learns faster, figures in
bench/bench_gp.py). An optional mean function m(s, a) (e.g. :class:`LinearMean`) is the part of
that output the GP does not learn: the GP is fit to the residual output − m(s, a), and the
model's mean is m + gp_weight · residual. The variance is the residual GP's, so information
gain is unchanged.

``gp_weight`` (n,) in [0, 1] scales each output's GP residual, mean and derivatives: 0 makes the
output the mean function's, 1 the full GP's. ``gp_mix`` (n, n) says which residual each output
uses: row i combines the GP's residuals (the identity: its own; the learner's guard may give an
output the residual that enters through the actuators instead). The learner's guard sets both
from how well the residuals predict transitions. The variance stays the GP's.
"""
from typing import Optional

import numpy as np

from .mean import LinearMean
from .mogp import MOGP

OUTPUTS = ('next', 'delta')
DEFAULT_OUTPUT = 'delta'


class DynamicsModel:
    """s' ≈ f(s, a) with n_state outputs over D = n_state + n_action inputs.

    gp_kwargs go to :class:`MOGP` (normalize, coupled, restarts, seed, noise_floor, ...).
    The fitted GP is ``gp``; it learns the output (s' or s' − s) minus ``mean`` (if any).
    """

    def __init__(self, n_state: int = 2, n_action: int = 1, output: str = DEFAULT_OUTPUT,
                 mean: Optional[LinearMean] = None, **gp_kwargs):
        if output not in OUTPUTS:
            raise ValueError(f'output must be one of {OUTPUTS}, got {output!r}')
        if mean is not None and (mean.n_state, mean.n_action) != (int(n_state), int(n_action)):
            raise ValueError(f'mean maps {mean.n_state} states and {mean.n_action} actions, '
                             f'the model {n_state} and {n_action}')
        self.n_state, self.n_action, self.output, self.mean = int(n_state), int(n_action), output, mean
        self.gp = MOGP(n_outputs=self.n_state, **gp_kwargs)
        self.gp_weight = np.ones(self.n_state)
        self.gp_mix = np.eye(self.n_state)

    def _split(self, S, A, S_next=None):
        """Inputs X (N, n+m) and GP targets (N, n): the output minus the mean, validated."""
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
        return X, S_next - self._offset(X)

    def _offset(self, X) -> np.ndarray:
        """The part of s' the GP does not learn at inputs X (N, n+m): s (delta) plus the mean."""
        S = X[:, :self.n_state]
        offset = S if self.output == 'delta' else np.zeros_like(S)
        if self.mean is not None:
            offset = offset + self.mean(S, X[:, self.n_state:])
        return offset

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

    _last = None   # (key, mean, var) of the GP's last prediction

    def _gp_predict(self, X: np.ndarray, full_cov: bool):
        """The GP's mean and variance at X; the last call's is kept.

        The viability test asks twice at the same inputs (the published mean and the full
        residual's, ``online/viable.weakest``).
        """
        key = (self.gp, self.gp.generation_, full_cov, X.shape, X.tobytes())
        if self._last is None or self._last[0] != key:
            self._last = (key, *self.gp.predict(X, full_cov=full_cov))
        return self._last[1].copy(), self._last[2].copy()

    def _predict(self, s, a, weight, mix, full_cov: bool):
        single = np.ndim(s) == 1
        X, _ = self._split(s, a)
        mean, var = self._gp_predict(X, full_cov)
        mean = (mean @ mix.T) * weight + self._offset(X)
        return (mean[0], var[0]) if single else (mean, var)

    def predict(self, s, a, full_cov: bool = False):
        """Mean and variance of s' at (s, a): (n, n_state) each, or (n_state,) for one point.

        The GP's residuals are mixed by ``gp_mix`` and scaled by ``gp_weight``. full_cov=True
        gives the (n, n_state, n_state) cross-covariance (s is known, so the variance of s'
        equals that of s' − s).
        """
        return self._predict(s, a, self.gp_weight, self.gp_mix, full_cov)

    def gp_mean(self, s, a) -> np.ndarray:
        """The model's mean with each output's own full GP residual, whatever the guard set."""
        return self._predict(s, a, 1.0, np.eye(self.n_state), False)[0]

    def held_out_gp_mean(self, S, A, S_next, folds) -> np.ndarray:
        """``gp_mean`` at each transition from the posterior without its fold (``MOGP.held_out_mean``).

        S, A, S_next: transitions the posterior holds; ``folds``: index arrays into them.
        """
        X, Y = self._split(S, A, S_next)
        return self.gp.held_out_mean(X, Y, folds) + self._offset(X)

    def linearize(self, s, a):
        """(A, B, f) of s' ≈ f + A (s − s*) + B (a − a*) at one point (s*, a*).

        A = ∂s'/∂s (n, n), B = ∂s'/∂a (n, m), f = predicted s' (n,): the GP's derivatives mixed
        by ``gp_mix`` and scaled by ``gp_weight``, plus I in A for delta outputs, plus the mean
        function's Jacobian.
        """
        X, _ = self._split(np.asarray(s, dtype=float).reshape(1, -1),
                           np.asarray(a, dtype=float).reshape(1, -1))
        w = self.gp_weight[:, None]
        J = self.gp_mix @ self.gp.jacobian(X[0])
        A, B = J[:, :self.n_state] * w, J[:, self.n_state:] * w
        f = (self.gp_mix @ self.gp.predict(X)[0][0]) * self.gp_weight + self._offset(X)[0]
        if self.output == 'delta':
            A = A + np.eye(self.n_state)
        if self.mean is not None:
            A0, B0 = self.mean.jacobian()
            A, B = A + A0, B + B0
        return A, B, f
