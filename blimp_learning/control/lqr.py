"""LQR tracking of a target state-action from the learned model's linearisation (DESIGN.md §5).

The learner publishes, at its target x* = [s*, a*], the discrete model
s' ≈ f* + A (s − s*) + B (a − a*). The tracker computes K with python-control's ``dlqr``
and the feed-forward that makes s* a fixed point of that model,
u_ff = a* + B⁺ (s* − f*), then commands a = sat(u_ff − K (s − s*)); once s is within
tolerance of s* it applies a* itself, so the transition observed is the one asked for.
"""
from dataclasses import dataclass
from typing import Optional, Tuple

import control
import numpy as np


class ModelRejected(ValueError):
    """The linear model cannot be tracked (non-finite, wrong shape or uncontrollable)."""


def validate_weights(Q, R, n_states: int, n_actions: int) -> Tuple[np.ndarray, np.ndarray]:
    """Q (n, n) symmetric positive semi-definite and R (m, m) symmetric positive definite."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    if Q.shape != (n_states, n_states) or not np.all(np.isfinite(Q)):
        raise ValueError(f'Q must be a finite {n_states}x{n_states} matrix, got shape {Q.shape}')
    if R.shape != (n_actions, n_actions) or not np.all(np.isfinite(R)):
        raise ValueError(f'R must be a finite {n_actions}x{n_actions} matrix, got shape {R.shape}')
    if not np.allclose(Q, Q.T) or np.linalg.eigvalsh(Q).min() < -1e-12:
        raise ValueError('Q must be symmetric positive semi-definite')
    if not np.allclose(R, R.T) or np.linalg.eigvalsh(R).min() <= 0:
        raise ValueError('R must be symmetric positive definite')
    return Q, R


@dataclass
class TrackingLaw:
    """The gains for one target: a = sat(u_ff − K (s − s*)), a* inside the tolerance."""

    K: np.ndarray        # (m, n)
    u_ff: np.ndarray     # (m,)
    s_star: np.ndarray   # (n,)
    a_star: np.ndarray   # (m,)


class LQRTracker:
    """Drives the state to s* and applies a* there.

    Parameters
    ----------
    Q, R : state (n, n) and action (m, m) weights of the discrete LQR cost.
    tolerance : (n,) per-state distance |s − s*| under which s counts as reached.
    a_min, a_max : action saturation (the motor command range).

    """

    def __init__(self, Q, R, tolerance, a_min: float = -1.0, a_max: float = 1.0):
        self.tolerance = np.asarray(tolerance, dtype=float)
        n = self.tolerance.size
        self.Q, self.R = validate_weights(Q, R, n, np.atleast_2d(R).shape[0])
        if not np.all(self.tolerance > 0):
            raise ValueError('tolerance must be positive')
        if not a_min < a_max:
            raise ValueError('a_min must be below a_max')
        self.a_min, self.a_max = float(a_min), float(a_max)
        self.law: Optional[TrackingLaw] = None

    def compute_law(self, A, B, f, s_star, a_star) -> TrackingLaw:
        """Gains for the model s' ≈ f + A (s − s*) + B (a − a*); ModelRejected if unusable."""
        n, m = self.Q.shape[0], self.R.shape[0]
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float)
        B = B.reshape(-1, 1) if B.ndim == 1 else B
        f, s_star, a_star = (np.ravel(np.asarray(v, dtype=float)) for v in (f, s_star, a_star))
        if A.shape != (n, n) or B.shape != (n, m) or f.size != n or s_star.size != n or a_star.size != m:
            raise ModelRejected('model shapes do not match Q and R')
        if not all(np.all(np.isfinite(v)) for v in (A, B, f, s_star, a_star)):
            raise ModelRejected('model has non-finite values')
        if np.linalg.matrix_rank(control.ctrb(A, B)) < n:
            raise ModelRejected('(A, B) is not controllable')
        try:
            K, _, _ = control.dlqr(A, B, self.Q, self.R)
        except Exception as exc:  # python-control raises several types for unsolvable Riccati
            raise ModelRejected(f'dlqr failed: {exc}') from exc
        K = np.asarray(K, dtype=float)
        if not np.all(np.isfinite(K)):
            raise ModelRejected('dlqr returned non-finite gains')
        u_ff = a_star + np.linalg.pinv(B) @ (s_star - f)
        return TrackingLaw(K=K, u_ff=u_ff, s_star=s_star, a_star=a_star)

    def set_model(self, A, B, f, s_star, a_star) -> TrackingLaw:
        """Compute and keep the law; on ModelRejected the previous law is dropped."""
        self.law = None
        self.law = self.compute_law(A, B, f, s_star, a_star)
        return self.law

    def reached(self, s) -> bool:
        """Whether s is within tolerance of the current s*."""
        if self.law is None:
            return False
        return bool(np.all(np.abs(np.asarray(s) - self.law.s_star) <= self.tolerance))

    def command(self, s) -> Tuple[np.ndarray, bool]:
        """(a, reached) for state s; a is a* when reached, else the saturated LQR action."""
        if self.law is None:
            raise RuntimeError('no tracking law: call set_model first')
        s = np.asarray(s, dtype=float)
        if self.reached(s):
            return np.clip(self.law.a_star, self.a_min, self.a_max), True
        with np.errstate(over='ignore', invalid='ignore'):   # a far-off s: the caller checks finiteness
            a = self.law.u_ff - self.law.K @ (s - self.law.s_star)
        return np.clip(a, self.a_min, self.a_max), False
