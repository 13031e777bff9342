"""The previous command as a model input: s' = f(s, a_prev, a) (docs/architecture.md §5).

With a motor lag the thrust at the start of a transition is (mostly) the steady thrust of the
command held over the period before, so s' depends on a_prev as well as on a. The model is a
``DynamicsModel`` over x = [s, a_prev, a] whose actions are [a_prev, a]; a nominal linear mean
A0 s + B0 a gets a zero column block for a_prev.

Every method takes actions of m columns, a command held over both periods (a_prev = a, the
steady map: a target x* = [s*, a*], the held-out sets, the hover), or of 2m columns [a_prev, a].
``linearize`` at a held command gives the contract's B (n, m) = ∂f/∂a_prev + ∂f/∂a: the effect of
a command held from the target on, the steady-state effect, which is what the tracker's
feed-forward a* + B⁺(s* − f*) assumes.
"""
from typing import Optional

import numpy as np

from blimp_learning.gp import DynamicsModel, LinearMean


def with_previous(S, A, n_action: int) -> np.ndarray:
    """Actions [a_prev, a] for rows S: A of m columns is held (a_prev = a), of 2m as given."""
    single = np.ndim(S) == 1
    A = np.asarray(A, dtype=float).reshape(1 if single else np.shape(S)[0], -1)
    if A.shape[1] == n_action:
        A = np.hstack([A, A])
    elif A.shape[1] != 2 * n_action:
        raise ValueError(f'actions must have {n_action} (held) or {2 * n_action} ([a_prev, a]) '
                         f'columns, got {A.shape[1]}')
    return A[0] if single else A


class PreviousActionModel:
    """A DynamicsModel over [s, a_prev, a] with the interface of one over [s, a] (module docstring).

    n_action is m, the size of one command; ``inner`` holds the model with 2m actions.
    """

    def __init__(self, n_state: int = 2, n_action: int = 1, output: str = 'next',
                 mean: Optional[LinearMean] = None, **gp_kwargs):
        if mean is not None:
            mean = LinearMean(mean.A0, np.hstack([np.zeros_like(mean.B0), mean.B0]))
        self.inner = DynamicsModel(n_state, 2 * n_action, output=output, mean=mean, **gp_kwargs)
        self.n_state, self.n_action, self.output = int(n_state), int(n_action), output

    @property
    def gp(self):
        """The MOGP over x = [s, a_prev, a]."""
        return self.inner.gp

    @gp.setter
    def gp(self, gp) -> None:
        self.inner.gp = gp

    @property
    def gp_weight(self) -> np.ndarray:
        """Per output, the share of the GP's residual used (``DynamicsModel.gp_weight``)."""
        return self.inner.gp_weight

    @gp_weight.setter
    def gp_weight(self, w) -> None:
        self.inner.gp_weight = w

    @property
    def gp_mix(self) -> np.ndarray:
        """Which GP residual each output uses (``DynamicsModel.gp_mix``)."""
        return self.inner.gp_mix

    @gp_mix.setter
    def gp_mix(self, mix) -> None:
        self.inner.gp_mix = mix

    @property
    def mean(self) -> Optional[LinearMean]:
        """The mean function over [s, a_prev, a] (a zero block for a_prev), or None."""
        return self.inner.mean

    def _actions(self, S, A) -> np.ndarray:
        return with_previous(S, A, self.n_action)

    def fit(self, S, A, S_next, **fit_kwargs) -> 'PreviousActionModel':
        """``DynamicsModel.fit`` with actions [a_prev, a] (or held)."""
        self.inner.fit(S, self._actions(S, A), S_next, **fit_kwargs)
        return self

    def add(self, S, A, S_next) -> 'PreviousActionModel':
        """``DynamicsModel.add``."""
        self.inner.add(S, self._actions(S, A), S_next)
        return self

    def condition(self, S, A, S_next, inducing=None) -> 'PreviousActionModel':
        """``DynamicsModel.condition``; ``inducing`` rows are full inputs [s, a_prev, a]."""
        self.inner.condition(S, self._actions(S, A), S_next, inducing=inducing)
        return self

    def forget(self, S, A, S_next) -> 'PreviousActionModel':
        """``DynamicsModel.forget``."""
        self.inner.forget(S, self._actions(S, A), S_next)
        return self

    def set_inducing(self, inducing, S, A, S_next) -> 'PreviousActionModel':
        """``DynamicsModel.set_inducing``; ``inducing`` rows are full inputs [s, a_prev, a]."""
        self.inner.set_inducing(inducing, S, self._actions(S, A), S_next)
        return self

    def predict(self, s, a, full_cov: bool = False):
        """``DynamicsModel.predict`` at (s, a) held or (s, [a_prev, a])."""
        return self.inner.predict(s, self._actions(s, a), full_cov=full_cov)

    def gp_mean(self, s, a) -> np.ndarray:
        """``DynamicsModel.gp_mean`` at (s, a) held or (s, [a_prev, a])."""
        return self.inner.gp_mean(s, self._actions(s, a))

    def held_out_gp_mean(self, S, A, S_next, folds) -> np.ndarray:
        """``DynamicsModel.held_out_gp_mean`` of transitions with A held or [a_prev, a]."""
        return self.inner.held_out_gp_mean(S, self._actions(S, A), S_next, folds)

    def linearize(self, s, a):
        """(A (n, n), B (n, m), f (n,)) at one point with the command a (m,) held.

        B = ∂f/∂a_prev + ∂f/∂a at a_prev = a: the effect of a command held from now on.
        """
        a = np.ravel(np.asarray(a, dtype=float))
        if a.size != self.n_action:
            raise ValueError(f'a must have {self.n_action} entries (a held command), got {a.size}')
        A, B2, f = self.inner.linearize(s, np.concatenate([a, a]))
        return A, B2[:, :self.n_action] + B2[:, self.n_action:], f


def model_inputs(X: np.ndarray, n_state: int, n_action: int, previous_action: bool) -> np.ndarray:
    """The model's inputs at state-actions X (N, n + m): [s, a_prev, a] with a_prev = a held."""
    if not previous_action:
        return X
    return np.hstack([X[:, :n_state], with_previous(X[:, :n_state], X[:, n_state:], n_action)])
