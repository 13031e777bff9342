"""A dynamics model with a nominal linear prior mean: s' = A0 s + B0 a + g(s, a), g ~ MOGP.

The GP learns only the residual g, so with little data the model (and the Jacobians the LQR
is computed from) falls back to the nominal model instead of to a zero-mean GP's flat,
uncontrollable derivatives. A0 = I, B0 = 0 is the Δ-target model; A0 = 0, B0 = 0 the paper's
next-state model. The residual GP's variance is the model's: information gain is unchanged.

``gp_weight`` (n,) in [0, 1] scales each output's GP residual, mean and derivatives: 0 makes the
output the nominal model's, 1 the full GP's (the learner's guard sets it from how well the
residual predicts new transitions). The variance stays the GP's.
"""
import numpy as np

from blimp_learning.gp import DynamicsModel


class PriorMeanModel:
    """DynamicsModel-compatible wrapper adding the prior mean A0 s + B0 a (gp_kwargs → MOGP)."""

    def __init__(self, A0, B0, **gp_kwargs):
        self.A0 = np.atleast_2d(np.asarray(A0, dtype=float))
        self.B0 = np.atleast_2d(np.asarray(B0, dtype=float))
        n, m = self.B0.shape
        if self.A0.shape != (n, n):
            raise ValueError(f'A0 must be {n}x{n} like B0 has {n} rows, got {self.A0.shape}')
        self.inner = DynamicsModel(n_state=n, n_action=m, target='next', **gp_kwargs)
        self.gp = self.inner.gp
        self.gp_weight = np.ones(n)

    def prior(self, S, A) -> np.ndarray:
        """The nominal next state A0 s + B0 a for rows S (N, n), A (N, m)."""
        S = np.atleast_2d(np.asarray(S, dtype=float))
        A = np.asarray(A, dtype=float).reshape(S.shape[0], -1)
        return S @ self.A0.T + A @ self.B0.T

    def fit(self, S, A, S_next, **fit_kwargs) -> 'PriorMeanModel':
        """Fit the residual GP to S_next − prior(S, A)."""
        self.inner.fit(S, A, np.asarray(S_next, dtype=float) - self.prior(S, A), **fit_kwargs)
        return self

    def add(self, S, A, S_next) -> 'PriorMeanModel':
        """Condition on more transitions without refitting hyperparameters."""
        self.inner.add(S, A, self._residual(S, A, S_next))
        return self

    def condition(self, S, A, S_next, inducing=None) -> 'PriorMeanModel':
        """Condition the residual GP on transitions, params fixed (DynamicsModel.condition)."""
        self.inner.condition(S, A, self._residual(S, A, S_next), inducing)
        return self

    def forget(self, S, A, S_next) -> 'PriorMeanModel':
        """Remove transitions from the residual GP's sparse posterior."""
        self.inner.forget(S, A, self._residual(S, A, S_next))
        return self

    def set_inducing(self, inducing, S, A, S_next) -> 'PriorMeanModel':
        """Move the residual GP's inducing inputs (DynamicsModel.set_inducing)."""
        self.inner.set_inducing(inducing, S, A, self._residual(S, A, S_next))
        return self

    def _residual(self, S, A, S_next) -> np.ndarray:
        return np.asarray(S_next, dtype=float) - self.prior(S, A)

    def gp_mean(self, s, a) -> np.ndarray:
        """The model's mean with the GP's full residual on every output, whatever ``gp_weight``."""
        mean, _ = self.inner.predict(s, a)
        return mean + (self.prior(s, a)[0] if np.ndim(s) == 1 else self.prior(s, a))

    def predict(self, s, a, full_cov: bool = False):
        """Mean and variance of s' (as DynamicsModel.predict), the residual scaled by ``gp_weight``."""
        mean, var = self.inner.predict(s, a, full_cov=full_cov)
        prior = self.prior(s, a)
        mean = mean * self.gp_weight
        return (mean + prior[0], var) if np.ndim(s) == 1 else (mean + prior, var)

    def linearize(self, s, a):
        """(A, B, f) of s' ≈ f + A (s − s*) + B (a − a*) at (s*, a*), prior included."""
        A, B, f = self.inner.linearize(s, a)
        w = self.gp_weight
        A, B, f = A * w[:, None], B * w[:, None], f * w
        return A + self.A0, B + self.B0, f + self.prior(np.ravel(s)[None], np.ravel(a)[None])[0]
