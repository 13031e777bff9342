"""LQR tracking of a target state-action from the learned model's linearisation (docs/architecture.md §3, §6).

The learner publishes, at its target x* = [s*, a*], the discrete model
s' ≈ f* + A (s − s*) + B (a − a*). The tracker computes K with python-control's ``dlqr``
and the feed-forward that makes s* a fixed point of that model,
u_ff = a* + B⁺ (s* − f*), then commands a = sat(u_ff − K (s − s*)); once s is within
tolerance of s* it applies a* itself, so the transition observed is the one asked for.

Targets at speed (ḣ* ≠ 0) are not fixed points of the plant, and regulating to one from the
wrong side is ill-posed: the LQR trades the h error against the ḣ error and may push away from
h* for ever to hold ḣ*. For a state [position, velocity] (n = 2) the tracker therefore runs a
small phase machine per target (``RunupParams.enabled``, the default):

* ``direct``: |ḣ*| ≤ ``min_speed``: the plain law above.
* ``runup``: regulate to the equilibrium s_r = (h_r, 0), h_r = h* − sign(ḣ*)·d, with
  d = ḣ*²/(2 α) the run-up distance at the design acceleration α = |B_ḣ|·a_max/(dt·scale)
  (the model's full authority over ``scale``), h_r clipped to the box widened by
  ``margin``. Its feed-forward is the fixed point of the linearisation at s_r,
  u_r = a* + B⁺((s_r − f*) − A (s_r − s*)), capped at ±``hold_limit`` (an extrapolation from
  s* at speed to rest is unreliable); the gain there is that of the nominal kinematics
  (``nominal_authority``), since far from x* the learned linearisation may be wrong.
* ``approach``: entered once the distance still to go, p = sign(ḣ*)(h* − h), covers what is
  needed to reach ḣ* from the current speed (p ≥ (ḣ*² − w|w|)/(2 α),
  w = sign(ḣ*)·ḣ, capped at the clipped run-up distance) or s is near s_r: the plain law toward
  s*, now ahead in the direction of ḣ* so that the h and ḣ errors push the same way; a* within
  tolerance. Having passed h* by more than ``overshoot`` unreached, it goes back to ``runup``.
  (Tracking a planned path that accelerates to ḣ* and ends on s* was tried: it reached s* on
  the drag-free nominal model, but on the blimp's closed loop it reached fewer targets.)
* ``recover``: s outside the box by more than ``recover_margin``: regulate to the nearest
  equilibrium inside the box (its h clipped ``recover_inset`` inside), until s is in the box.
"""
from collections import Counter
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from blimp_learning.control.linear import controllable

# The run-up settings' parameter names before they moved under ``runup.``: old -> new. rclpy
# ignores an undeclared parameter, so a params file with an old name would run on the default.
RENAMED = {
    'runup': 'runup.enabled',
    'runup_min_speed': 'runup.min_speed',
    'runup_scale': 'runup.scale',
    'runup_margin': 'runup.margin',
    'runup_tolerance': 'runup.tolerance',
    'overshoot': 'runup.overshoot',
    'recover_margin': 'runup.recover_margin',
    'recover_inset': 'runup.recover_inset',
    'hold_limit': 'runup.hold_limit',
    'nominal_authority': 'runup.nominal_authority',
}


def python_control():
    """The python-control package, imported at its first use.

    Its package import pulls in matplotlib.pyplot, scipy.signal and scipy.stats (4 s of a 4.5 s
    controller start here, ``python -X importtime``), which the controller's first (safe)
    command must not wait for.
    """
    import control
    return control


# The controller node's defaults for the parameters Q, R (diagonals) and tolerance.
DEFAULT_Q, DEFAULT_R, DEFAULT_TOLERANCE = (10.0, 1.0), (1.0,), (0.05, 0.05)


class ModelRejected(ValueError):
    """The linear model cannot be tracked (non-finite, wrong shape or uncontrollable)."""


def weight_matrix(values, n: int, name: str) -> np.ndarray:
    """The (n, n) weight matrix of a parameter: n values (its diagonal) or n*n (row-major).

    ValueError naming ``name`` for any other number of values.
    """
    v = np.ravel(np.asarray(values, dtype=float))
    if v.size == n:
        return np.diag(v)
    if v.size == n * n:
        return v.reshape(n, n)
    raise ValueError(f'parameter {name}: expected {n} (diagonal) or {n * n} values, got {v.size}')


def validate_weights(Q, R, n_states: int, n_actions: int) -> Tuple[np.ndarray, np.ndarray]:
    """Q (n, n) symmetric positive semi-definite and R (m, m) symmetric positive definite."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    for name, M, n in (('Q', Q, n_states), ('R', R, n_actions)):
        if M.shape != (n, n):
            raise ValueError(f'{name} must be a {n}x{n} matrix, got shape {M.shape}')
        if not np.all(np.isfinite(M)):
            raise ValueError(f'{name} must be finite, got {M.tolist()}')
    if not np.allclose(Q, Q.T) or np.linalg.eigvalsh(Q).min() < -1e-12:
        raise ValueError('Q must be symmetric positive semi-definite')
    if not np.allclose(R, R.T) or np.linalg.eigvalsh(R).min() <= 0:
        raise ValueError('R must be symmetric positive definite')
    return Q, R


@dataclass
class TrackingLaw:
    """The gains for one target: a = sat(u_ff − K (s − s*)), a* inside the tolerance.

    For a target at speed, also the run-up point and its feed-forward.
    """

    K: np.ndarray        # (m, n)
    u_ff: np.ndarray     # (m,)
    s_star: np.ndarray   # (n,)
    a_star: np.ndarray   # (m,)
    A: Optional[np.ndarray] = None   # the linearisation, kept for equilibrium feed-forwards
    B: Optional[np.ndarray] = None
    f: Optional[np.ndarray] = None
    s_runup: Optional[np.ndarray] = None   # (n,) run-up equilibrium (None: no run-up)
    u_runup: Optional[np.ndarray] = None   # (m,) its feed-forward
    accel: float = 0.0                     # α used for the run-up distances [m/s²]
    hold_limit: float = np.inf             # |equilibrium feed-forward| cap

    def equilibrium_ff(self, s_eq: np.ndarray) -> np.ndarray:
        """Feed-forward making s_eq a fixed point of the linearisation, capped at hold_limit.

        The linearisation is extrapolated from s* (at speed) to a state at rest, through the
        drag's curvature and, early on, a poorly learned A: the cap keeps the hold near hover.
        """
        u = self.a_star + np.linalg.pinv(self.B) @ ((s_eq - self.f) - self.A @ (s_eq - self.s_star))
        return np.clip(u, -self.hold_limit, self.hold_limit)


def _vector(v, n: int, name: str) -> np.ndarray:
    v = np.ravel(np.asarray(v, dtype=float))
    if v.size != n or not np.all(np.isfinite(v)):
        raise ValueError(f'{name}: must be {n} finite values')
    return v


@dataclass(frozen=True)
class RunupParams:
    """How a target at speed is approached and a state far outside the box recovered.

    The controller node's parameters ``runup.<field>`` (module docstring for the phases).

    enabled : approach targets with |ḣ*| > min_speed from a run-up point behind them, and
        recover from far outside the box; False: the plain law for every target.
    min_speed : |ḣ*| [m/s] up to which the target is tracked directly.
    scale : full authority over the design acceleration (> 1: drag and the LQR's partial
        authority lengthen the run; the blimp needs ≈ 1.45 to reach 0.56 m/s).
    margin : h_r may lie this far [m] outside the box.
    tolerance : (n,) |s − s_r| under which the run-up point counts as reached.
    overshoot : [m] past h* by this much, an approach has missed and the run-up restarts.
    recover_margin : (n,) the state is far outside the box past box ± this margin.
    recover_inset : [m] the recovery equilibrium's h lies this far inside the box.
    hold_limit : cap on |feed-forward| at the run-up and recovery equilibria (near hover).
    nominal_authority : Δḣ per period at a = 1 of the nominal model (dt·k_T/m_eff): the holds
        at the run-up and recovery equilibria use the dlqr gain of h' = h + dt·ḣ,
        ḣ' = ḣ + nominal_authority·a, so a wrong learned linearisation cannot run away there.
    """

    enabled: bool = True
    min_speed: float = 0.1
    scale: float = 1.5
    margin: float = 0.25
    tolerance: tuple = (0.15, 0.1)
    overshoot: float = 0.2
    recover_margin: tuple = (0.5, 0.4)
    recover_inset: float = 0.2
    hold_limit: float = 0.3
    nominal_authority: float = 0.04

    def validate(self, n: int = 2) -> 'RunupParams':
        """Raise ValueError naming the first bad field (``runup.<field>: ...``); return self."""
        scalars = ('min_speed', 'scale', 'margin', 'overshoot', 'recover_inset', 'hold_limit',
                   'nominal_authority')
        values = {name: getattr(self, name) for name in scalars}
        checks = [(name, lambda v=v: bool(np.isfinite(v) and v >= 0), 'must be finite and non-negative')
                  for name, v in values.items()]
        checks += [
            ('scale', lambda: self.scale > 0, 'must be positive'),
            ('nominal_authority', lambda: self.nominal_authority > 0, 'must be positive'),
            ('tolerance', lambda: _finite(self.tolerance, n) and min(self.tolerance) > 0,
             f'must be {n} positive values'),
            ('recover_margin', lambda: _finite(self.recover_margin, n) and min(self.recover_margin) >= 0,
             f'must be {n} non-negative values'),
            ('recover_margin', lambda: self.recover_margin[0] > self.margin,
             'its h entry must exceed runup.margin (run-ups would recover)'),
        ]
        for name, ok, why in checks:
            if not ok():
                raise ValueError(f'runup.{name}: {why}')
        return self


def _finite(v, n: int) -> bool:
    v = np.ravel(np.asarray(v, dtype=float))
    return v.size == n and bool(np.all(np.isfinite(v)))


class LQRTracker:
    """Drives the state to s* and applies a* there; targets at speed are approached with a run-up.

    Parameters
    ----------
    Q, R : state (n, n) and action (m, m) weights of the discrete LQR cost.
    tolerance : (n,) per-state distance |s − s*| under which s counts as reached.
    a_min, a_max : action saturation (the motor command range).
    runup : RunupParams (only for n = 2, [h, ḣ]; with other state sizes the plain law is used).
    dt : state period [s] (the design acceleration α = |B_ḣ|·a_max/(dt·runup.scale)).
    box_lo, box_hi : (n,) state box [h, ḣ] of the targets.

    """

    def __init__(self, Q, R, tolerance, a_min: float = -1.0, a_max: float = 1.0, *,
                 runup: RunupParams = RunupParams(), dt: float = 0.25,
                 box_lo=(-1.0, -0.6), box_hi=(1.0, 0.6)):
        self.tolerance = np.asarray(tolerance, dtype=float)
        n = self.tolerance.size
        self.Q, self.R = validate_weights(Q, R, n, np.atleast_2d(R).shape[0])
        if not np.all(self.tolerance > 0):
            raise ValueError('tolerance: must be positive')
        if not a_min < a_max:
            raise ValueError('a_min: must be below a_max')
        self.a_min, self.a_max = float(a_min), float(a_max)
        self.params = runup
        self.runup = bool(runup.enabled) and n == 2
        if self.runup:
            runup.validate(n)
            self.box_lo, self.box_hi = _vector(box_lo, n, 'box_lo'), _vector(box_hi, n, 'box_hi')
            checks = [
                ('dt', np.isfinite(dt) and dt > 0, 'must be positive and finite'),
                ('box_hi', bool(np.all(self.box_hi > self.box_lo)), 'must exceed box_lo in every entry'),
                ('runup.recover_inset', 2 * runup.recover_inset < self.box_hi[0] - self.box_lo[0],
                 'must be in [0, half the box height)'),
            ]
            for name, ok, why in checks:
                if not ok:
                    raise ValueError(f'{name}: {why}')
            self.dt = float(dt)
        self._K_hold: Optional[np.ndarray] = None
        self.law: Optional[TrackingLaw] = None
        self.phase = 'direct'
        self.phase_counts: Counter = Counter()   # commands per phase (diagnostics)

    @property
    def K_hold(self) -> np.ndarray:
        """The gain of the holds (run-up point, recovery), computed at its first use.

        The holds use the gain of the nominal kinematics, not the target's: far from x* a
        learned linearisation can even have the wrong sign.
        """
        if not self.runup:
            raise AttributeError('K_hold: no holds without the run-up')
        if self._K_hold is None:
            A_k = np.array([[1.0, self.dt], [0.0, 1.0]])
            B_k = np.array([[0.0], [float(self.params.nominal_authority)]]) @ np.ones((1, self.R.shape[0]))
            self._K_hold = np.asarray(python_control().dlqr(A_k, B_k, self.Q, self.R)[0], dtype=float)
        return self._K_hold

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
        control = python_control()
        if not controllable(A, B):
            raise ModelRejected('(A, B) is not controllable')
        try:
            K, _, _ = control.dlqr(A, B, self.Q, self.R)
        except Exception as exc:  # python-control raises several types for unsolvable Riccati
            raise ModelRejected(f'dlqr failed: {exc}') from exc
        K = np.asarray(K, dtype=float)
        if not np.all(np.isfinite(K)):
            raise ModelRejected('dlqr returned non-finite gains')
        u_ff = a_star + np.linalg.pinv(B) @ (s_star - f)
        law = TrackingLaw(K=K, u_ff=u_ff, s_star=s_star, a_star=a_star, A=A, B=B, f=f,
                          hold_limit=self.params.hold_limit if self.runup else np.inf)
        if self.runup and abs(s_star[1]) > self.params.min_speed:
            law.accel = float(np.linalg.norm(B[1]) * self.a_max / self.dt / self.params.scale)
            if law.accel > 0:
                d = s_star[1] ** 2 / (2 * law.accel)
                lo, hi = self.box_lo[0] - self.params.margin, self.box_hi[0] + self.params.margin
                h_r = float(np.clip(s_star[0] - np.sign(s_star[1]) * d, lo, hi))
                law.s_runup = np.array([h_r, 0.0])
                law.u_runup = law.equilibrium_ff(law.s_runup)
                if not np.all(np.isfinite(law.u_runup)):
                    law.s_runup = law.u_runup = None
        return law

    def set_model(self, A, B, f, s_star, a_star, f_ends=None, braking=None) -> TrackingLaw:
        """Compute and keep the law; on ModelRejected the previous law is dropped.

        ``f_ends`` and ``braking`` (the action's ends, the MPC's) are not used.

        A new target starts in ``direct`` or ``runup``; a re-publication of the same target (a
        refreshed linearisation) keeps the phase.
        """
        previous = self.law
        self.law = None
        law = self.compute_law(A, B, f, s_star, a_star)
        same = (previous is not None and np.array_equal(previous.s_star, law.s_star)
                and np.array_equal(previous.a_star, law.a_star))
        if law.s_runup is None:
            self.phase = 'direct'
        elif not same or self.phase == 'direct':
            self.phase = 'runup'
        self.law = law
        return law

    def reached(self, s) -> bool:
        """Whether s is within tolerance of the current s*."""
        if self.law is None:
            return False
        return bool(np.all(np.abs(np.asarray(s) - self.law.s_star) <= self.tolerance))

    # --- the phase machine -------------------------------------------------------------------

    def _far_outside(self, s: np.ndarray) -> bool:
        margin = np.asarray(self.params.recover_margin)
        lo, hi = self.box_lo - margin, self.box_hi + margin
        return bool(np.any(s < lo) or np.any(s > hi))

    def _inside(self, s: np.ndarray) -> bool:
        return bool(np.all(s >= self.box_lo) and np.all(s <= self.box_hi))

    def _ready_to_approach(self, s: np.ndarray) -> bool:
        """Enough distance ahead to reach ḣ* from the current speed, or at the run-up point."""
        law = self.law
        sigma = np.sign(law.s_star[1])
        p = sigma * (law.s_star[0] - s[0])                   # distance still to go toward h*
        w = sigma * s[1]                                     # speed in the target's direction
        p_need = (law.s_star[1] ** 2 - w * abs(w)) / (2 * law.accel)
        p_runup = sigma * (law.s_star[0] - law.s_runup[0])  # the (clipped) run-up distance
        near = bool(np.all(np.abs(s - law.s_runup) <= np.asarray(self.params.tolerance)))
        return near or p >= min(p_need, p_runup)

    def _update_phase(self, s: np.ndarray) -> None:
        law = self.law
        if self.runup and self._far_outside(s):
            self.phase = 'recover'
        elif self.phase == 'recover' and self._inside(s):
            self.phase = 'direct' if law.s_runup is None else 'runup'
        if law.s_runup is None or self.phase in ('direct', 'recover'):
            return
        if self.phase == 'approach':
            passed = np.sign(law.s_star[1]) * (s[0] - law.s_star[0])
            if passed > self.params.overshoot and not self.reached(s):
                self.phase = 'runup'                               # missed: run up again
        if self.phase == 'runup' and self._ready_to_approach(s):
            self.phase = 'approach'

    def command(self, s) -> Tuple[np.ndarray, bool]:
        """(a, reached) for state s; a is a* when reached, else the saturated LQR action."""
        if self.law is None:
            raise RuntimeError('no tracking law: call set_model first')
        s = np.asarray(s, dtype=float)
        law = self.law
        if self.runup and np.all(np.isfinite(s)):
            self._update_phase(s)
        self.phase_counts[self.phase] += 1
        if self.phase == 'recover':
            inset = self.params.recover_inset
            lo, hi = self.box_lo[0] + inset, self.box_hi[0] - inset
            s_eq = np.array([float(np.clip(s[0], lo, hi)), 0.0])
            return self._regulate(s, s_eq, law.equilibrium_ff(s_eq), self.K_hold), False
        if self.reached(s):
            return np.clip(law.a_star, self.a_min, self.a_max), True
        if self.phase == 'runup':
            return self._regulate(s, law.s_runup, law.u_runup, self.K_hold), False
        return self._regulate(s, law.s_star, law.u_ff), False

    def _regulate(self, s: np.ndarray, s_ref: np.ndarray, u_ref: np.ndarray, K=None) -> np.ndarray:
        K = self.law.K if K is None else K
        with np.errstate(over='ignore', invalid='ignore'):   # a far-off s: the caller checks finiteness
            a = u_ref - K @ (s - s_ref)
        return np.clip(a, self.a_min, self.a_max)
