"""Mean functions: the part of a dynamics model's output the GP does not learn (docs/architecture.md §5)."""
import numpy as np


class LinearMean:
    """m(s, a) = A0 s + B0 a, a nominal linear model with A0 (n, n), B0 (n, m).

    The GP then learns only the residual, so with little data the model (and the Jacobians the
    LQR is computed from) falls back to the nominal model instead of to a zero-mean GP's flat,
    uncontrollable derivatives.
    """

    def __init__(self, A0, B0):
        self.A0 = np.atleast_2d(np.asarray(A0, dtype=float))
        self.B0 = np.atleast_2d(np.asarray(B0, dtype=float))
        n = self.B0.shape[0]
        if self.A0.shape != (n, n):
            raise ValueError(f'A0 must be {n}x{n} like B0 has {n} rows, got {self.A0.shape}')

    @property
    def n_state(self) -> int:
        """n, the states it maps."""
        return self.B0.shape[0]

    @property
    def n_action(self) -> int:
        """m, the actions it maps."""
        return self.B0.shape[1]

    def __call__(self, S, A) -> np.ndarray:
        """A0 s + B0 a for rows S (N, n), A (N, m): (N, n)."""
        S = np.atleast_2d(np.asarray(S, dtype=float))
        A = np.asarray(A, dtype=float).reshape(S.shape[0], -1)
        return S @ self.A0.T + A @ self.B0.T

    def jacobian(self) -> tuple:
        """(∂m/∂s (n, n), ∂m/∂a (n, m)), the same everywhere."""
        return self.A0, self.B0
