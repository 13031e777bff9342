"""Constrained MPC of the heave loop on the learned model's linearisation (docs/architecture.md §3).

The learner publishes, at its target x* = [s*, a*], the discrete model
s' ≈ f* + A (s − s*) + B (a − a*) (state s = [h, ḣ], action a). Every period the tracker
solves, with OSQP, over states s_1..s_N, actions a_0..a_{N−1} and slacks e_1..e_N:

    min  Σ_k (s_k − s*)ᵀ W_k (s_k − s*) + R_k (a_k − a_ref)² + R_Δ (a_k − a_{k−1})² + ρ Σ_k 1ᵀ(e_k + e_k²)
    s.t. s_{k+1} = f* + A (s_k − s*) + B (m_k − a*),   a_min ≤ a_k ≤ a_max,
         lo − e_k ≤ s_k ≤ hi + e_k,   e_k ≥ 0

with s_0 the measured state (never bounded) and a_{−1} the previous command. m_k = (1 − κ) a_k +
κ a_{k−1} is the thrust a motor lag of time constant ``motor_lag`` gives over step k
(κ = linear.lag_share): with a lag of 0.2 s a lag-free plan braked a period late after a run-up at
full thrust and met the held-out blimp's ceiling (node flights, seed 5). The state box is soft
(ρ = ``slack_weight``): a hard bound on s_1 would be infeasible for any measured state too fast to
be brought inside in one period. The QP is built once; each period only ``update``s q, l, u (Px
and Ax on a new model or weights), warm-started, with the sparsity pattern kept.

Where the learner publishes the action's ends (s' at (s*, a_min) and (s*, a_max)) and its
braking (contract.jacobians_fields):

* step k's B is the secant from f* to the end on a_k's side of a*, the side taken from the last
  plan (the asymmetric thrust: a tangent at a* = 0.9 promised 1.7x the reverse thrust's braking);
  the Riccati cost, the feed-forward and α use the ends' mean slope;
* every planned state is bounded, softly, by the stopping envelope (control/envelope.py);
* a* is applied on reaching s* only if the state it leads to, and the state a period of braking
  after that leads to (both with the lag), can still stop inside the box; else the plan is solved
  (``counts['a_star_withheld']``).

Measured in the numpy loop (bench_envelope: 4 seeds x both blimps, 300 s): the ceiling contacts
were all braking too late from ḣ = 0.3-0.45 m/s; with the ends, the envelope and the learner's
viable test from the asked transition's end they fell from 9 to 1 per 8 flights.

* Target at rest (|ḣ*| ≤ ``min_speed``): W_k = Q, W_N = the discrete Riccati solution of
  (A, B, Q, R), a_ref = LQRTracker's feed-forward a* + B⁺(s* − f*): with no constraint active
  and no lag the first action is the LQR law.
* Target at speed: s* is no fixed point. ``reference='arrival'`` weighs s* at one step only,
  the planned arrival k_a, with ``arrival_weight``·diag(1/tolerance²), and R (a − a*)² on
  a_{k_a}, the action asked at s*, ``R_away``·R on the others; so the plan runs up, passes s*
  and brakes for the box (R on every step put the run-up off until the target timed out:
  mpc_params). k_a starts at ⌈T/dt⌉, T the minimum time of a double integrator of acceleration
  α = |B_ḣ|(a_max − a_min)/(2·dt·``arrival_scale``) from s to s*; it counts down while the plan
  arrives within tolerance, else slips a period (to at most N), and is predicted again after a
  miss. ``'every_step'`` weighs s* at every step (W_N = Riccati), the LQR's cost. Measured
  (bench/bench_control.py, BlimpHeave.realistic on its own linearisation at 240 targets):
  'arrival' reached 117, 'every_step' 45, LQRTracker 78, past |h| = 1.1 m in 2.8 %, 0.5 %
  and 15 % of the periods.
* Steady motion (|ḣ'(x*) − ḣ*| ≤ STEADY_TOL, a goal's: online/goals.py): as at rest at any ḣ*, a_ref = a*,
  step k's reference s* + (j + k)·[ḣ* dt, 0] (j: commands since set_model), no a* within tolerance.
Within ``tolerance`` of s* the tracker applies a* (LQRTracker's rule, see above). A failed solve (status
other than solved, or a non-finite result) applies the last solved plan's action for this
period, then, with no plan left, ``safe_command``; ``counts`` tallies each outcome and status.
"""
import math
import time
from collections import Counter, deque
from dataclasses import dataclass, replace
from typing import Optional, Tuple

import numpy as np
import osqp
import scipy.sparse as sp

from blimp_learning.control.envelope import TANGENTS, stoppable, tangent_rows
from blimp_learning.control.linear import controllable, lag_share, min_time
from blimp_learning.control.mpc_params import SOLVER_FIELDS, MPCParams
from blimp_learning.control.qp import constraint_matrix, hessian, pattern, status_name, time_summary

SECANT_MIN_SPAN = 0.05   # |a_end − a*| below which the tangent B stands for the secant
STEADY_TOL = 1e-9   # m/s: |ḣ'(x*) − ḣ*| of a steady motion (goals.trim's roots: 1e-12)


@dataclass
class MPCModel:
    """One target's affine model, its terminal weight and the action reference."""

    A: np.ndarray        # (2, 2)
    B: np.ndarray        # (2, 1)
    f: np.ndarray        # (2,)
    s_star: np.ndarray   # (2,)
    a_star: np.ndarray   # (1,)
    P: np.ndarray        # (2, 2) discrete Riccati solution of (A, B, Q, R)
    a_ref: float         # a* at speed, the feed-forward a* + B⁺(s* − f*) at rest
    at_speed: bool
    accel: float         # α of the arrival prediction [m/s²]
    B_lo: np.ndarray     # (2, 1) secant of the model from a* down to a_min (B without f_ends)
    B_hi: np.ndarray     # (2, 1) secant from a* up to a_max
    f_ends: Optional[np.ndarray] = None    # (2, 2) the model's s' at (s*, a_min), (s*, a_max)
    braking: Optional[np.ndarray] = None   # (2,) [m/s²] toward the ceiling, the floor: the envelope
    drift: Optional[np.ndarray] = None     # (2,) a steady motion's reference per period, [ḣ* dt, 0]
    lag: float = 0.0                       # κ (linear.lag_share): step k plans with (1 − κ) a_k + κ a_{k−1}


class MPCTracker:
    """Plans N steps on the learned linearisation; LQRTracker's ``set_model``, ``command``, ``reached``.

    Parameters
    ----------
    params : MPCParams.
    Q, R : the controller's state weight (2 values, diagonal, or 4, row-major) and action weight.
    tolerance : (2,) per-state distance |s − s*| under which s counts as reached.
    a_min, a_max : hard action limits.
    dt : state period [s]. box_lo, box_hi : (2,) soft state box [h, ḣ].
    safe_command : the action after a failed solve with no plan left.

    """

    def __init__(self, params: Optional[MPCParams] = None, tolerance=(0.05, 0.05), a_min: float = -1.0,
                 a_max: float = 1.0, *, Q=(10.0, 1.0), R=(1.0,), dt: float = 0.25, box_lo=(-1.0, -0.6),
                 box_hi=(1.0, 0.6), safe_command: float = 0.0):
        from blimp_learning.control.lqr import validate_weights, weight_matrix
        Qm, Rm = validate_weights(weight_matrix(Q, 2, 'Q'), weight_matrix(R, 1, 'R'), 2, 1)
        self.Q, self.R = Qm, float(Rm[0, 0])
        self.tolerance = np.asarray(tolerance, dtype=float)
        self.box_lo, self.box_hi = np.asarray(box_lo, dtype=float), np.asarray(box_hi, dtype=float)
        checks = [
            ('tolerance', self.tolerance.shape == (2,) and bool(np.all(self.tolerance > 0)),
             'must be 2 positive values'),
            ('a_min', a_min < a_max, 'must be below a_max'),
            ('dt', math.isfinite(dt) and dt > 0, 'must be positive and finite'),
            ('box_hi', self.box_lo.shape == self.box_hi.shape == (2,)
             and bool(np.all(self.box_hi > self.box_lo)), 'must exceed box_lo in every entry (2 values)'),
            ('safe_command', a_min <= safe_command <= a_max, 'must be within [a_min, a_max]'),
        ]
        for name, ok, why in checks:
            if not ok:
                raise ValueError(f'{name}: {why}')
        self.a_min, self.a_max, self.dt = float(a_min), float(a_max), float(dt)
        self.safe_command = float(safe_command)
        self.law: Optional[MPCModel] = None
        self.phase = 'direct'
        self.phase_counts: Counter = Counter()          # commands per phase (diagnostics)
        self.counts: Counter = Counter()                # solve outcomes and OSQP statuses
        self.solve_times: deque = deque(maxlen=10000)   # [s] per solve, update + solve
        self.iterations: deque = deque(maxlen=10000)
        self.last_command: Optional[float] = None
        self.plan: Optional[np.ndarray] = None          # (N,) actions of the last solved QP
        self.plan_age = 0                               # periods since it was solved
        self.arrival = 0                                # steps to the planned arrival (< 1: predict)
        self.configure(MPCParams() if params is None else params)

    def configure(self, params: MPCParams) -> None:
        """New settings (ValueError naming a bad one); the plan is kept, the QP rebuilt if needed."""
        params.validate()
        old, self.params = getattr(self, 'params', None), params
        if old is not None and self._solver is not None and replace(old, **{
                k: getattr(params, k) for k in SOLVER_FIELDS}) == params:
            self._solver.update_settings(**params.solver_settings())
            return
        self.N = params.horizon
        N = self.N   # variables z = [s_1..s_N | a_0..a_{N−1} | e_1..e_N]
        self._iS, self._iU, self._iE = slice(0, 2 * N), slice(2 * N, 3 * N), slice(3 * N, 5 * N)
        self._P_pattern = pattern(np.triu(self._hessian([np.ones((2, 2))] * N, 1.0)))
        ones, c = np.ones((2, 1)), np.ones(len(TANGENTS))
        self._A_pattern = pattern(constraint_matrix(ones @ ones.T, [ones] * N, 0.5, (c, c)))
        self._solver, self._weights_key, self._sides = None, None, None
        if self.plan is not None and self.plan.size != N:
            self.plan = None
        if self.law is not None:
            law = self.law
            self.set_model(law.A, law.B, law.f, law.s_star, law.a_star, law.f_ends, law.braking)

    # --- the QP's matrices: dense, gathered at the fixed sparsity pattern ------------------------

    def _hessian(self, W, R_delta: float, r=None) -> np.ndarray:
        return hessian(W, np.full(self.N, self.R) if r is None else r, R_delta, self.params.slack_weight)

    def _constraint_matrix(self, A: np.ndarray, Bs, braking, lag: float) -> np.ndarray:
        env = None if braking is None else self._envelope(braking)[::2]   # the ceiling's and floor's c
        return constraint_matrix(A, Bs, lag, env)

    def _envelope(self, braking) -> tuple:
        """(c, b) of the ceiling's and (c, b) of the floor's tangent rows (``envelope.tangent_rows``)."""
        up, down = (None, None) if braking is None else braking
        return (*tangent_rows(up, float(self.box_hi[0])), *tangent_rows(down, -float(self.box_lo[0])))

    def _state_weights(self, s: np.ndarray) -> Tuple[list, int]:
        """W_1..W_N and the arrival step k_a (0: s* weighted at every step)."""
        law, N = self.law, self.N
        if not law.at_speed or self.params.reference == 'every_step':
            return [self.Q] * (N - 1) + [law.P], 0
        if self.arrival < 1:       # a new target, or the last arrival passed unreached
            T = min_time(s[0], s[1], law.s_star[0], law.s_star[1], law.accel)
            self.arrival = int(np.clip(math.ceil(T / self.dt - 1e-9), 1, N)) if math.isfinite(T) else N
        Wa = self.params.arrival_weight * np.diag(1.0 / self.tolerance ** 2)
        return [Wa if k == self.arrival else np.zeros((2, 2)) for k in range(1, N + 1)], self.arrival

    def _action_weights(self, k_a: int) -> np.ndarray:
        """R per planned action: R everywhere, or at speed (k_a > 0) R on a_{k_a}, R·R_away elsewhere."""
        if not k_a:
            return np.full(self.N, self.R)
        r = np.full(self.N, self.R * self.params.R_away)
        if k_a < self.N:
            r[k_a] = self.R
        return r

    # --- the tracker's interface -------------------------------------------------------------------

    def set_model(self, A, B, f, s_star, a_star, f_ends=None, braking=None) -> MPCModel:
        """Keep the model s' ≈ f + A (s − s*) + B (a − a*); ModelRejected (law dropped) if unusable.

        With ``f_ends`` ((2, 2): s' at (s*, a_min), (s*, a_max)) the plan's step k uses the secant
        from f* to the end on its side of a* (``_guess_sides``) instead of B; with ``braking``
        ((2,) toward the ceiling, the floor) its states are bounded by the stopping envelope.

        A re-publication of the same target (a refreshed linearisation) keeps the planned arrival.
        """
        import control

        from blimp_learning.control.lqr import ModelRejected
        previous, self.law = self.law, None
        A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
        B = B.reshape(-1, 1) if B.ndim == 1 else B
        f, s_star, a_star = (np.ravel(np.asarray(v, dtype=float)) for v in (f, s_star, a_star))
        if A.shape != (2, 2) or B.shape != (2, 1) or f.size != 2 or s_star.size != 2 or a_star.size != 1:
            raise ModelRejected('model shapes do not match the heave loop (2 states, 1 action)')
        if not all(np.all(np.isfinite(v)) for v in (A, B, f, s_star, a_star)):
            raise ModelRejected('model has non-finite values')
        if not controllable(A, B):
            raise ModelRejected('(A, B) is not controllable')
        if not all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in (f_ends, braking)
                   if v is not None):
            raise ModelRejected('the action\'s ends or the braking are not finite')
        sides, B_plan, span = [B, B], B, self.a_max - self.a_min
        if f_ends is not None:   # the secants; the ends' mean slope: terminal cost, feed-forward, α
            f_ends = np.asarray(f_ends, dtype=float).reshape(2, 2)
            B_plan = ((f_ends[1] - f_ends[0]) / span).reshape(2, 1)
            for i, a_end in enumerate((self.a_min, self.a_max)):
                if abs(a_end - a_star[0]) < SECANT_MIN_SPAN:
                    continue
                secant = ((f_ends[i] - f) / (a_end - a_star[0])).reshape(2, 1)
                if secant[1, 0] * B[1, 0] > 0:
                    sides[i] = secant   # else B: a secant against the thrust's sign is no model to plan by
        if braking is not None:
            braking = np.asarray(braking, dtype=float).reshape(2)
        if B_plan is not B and not controllable(A, B_plan):
            raise ModelRejected('(A, B) by the action\'s ends is not controllable')
        try:
            P = np.asarray(control.dare(A, B_plan, self.Q, np.array([[self.R]]))[0], dtype=float)
        except Exception as exc:  # python-control raises several types for unsolvable Riccati
            raise ModelRejected(f'dare failed: {exc}') from exc
        if not np.all(np.isfinite(P)):
            raise ModelRejected('dare returned a non-finite solution')
        drift = np.array([s_star[1] * self.dt, 0.0]) if abs(f[1] - s_star[1]) <= STEADY_TOL else None
        at_speed = abs(s_star[1]) > self.params.min_speed and drift is None
        u_ff = float(a_star[0] + (np.linalg.pinv(B_plan) @ (s_star - f))[0])
        a_ref = float(np.clip(a_star[0] if at_speed or drift is not None else u_ff, self.a_min, self.a_max))
        accel = float(abs(B_plan[1, 0]) * span / (2 * self.dt * self.params.arrival_scale))
        law = MPCModel(A, B, f, s_star, a_star, 0.5 * (P + P.T), a_ref, at_speed, accel, *sides, f_ends,
                       braking, drift, lag_share(self.params.motor_lag, self.dt))
        if self._solver is None:   # set up once: later models reach it by update(Px, Ax) in _solve
            Ax = self._constraint_matrix(A, [B] * self.N, braking, law.lag)[self._A_pattern[0],
                                                                            self._A_pattern[1]]
            rows, _, indptr, shape = self._P_pattern
            Px = self._hessian([law.P] * self.N, self.params.R_delta)[rows, self._P_pattern[1]]
            P_csc = sp.csc_matrix((Px, rows, indptr), shape=shape)
            A_csc = sp.csc_matrix((Ax, self._A_pattern[0], self._A_pattern[2]), shape=self._A_pattern[3])
            self._solver = osqp.OSQP()
            inf = np.full(self._A_pattern[3][0], np.inf)
            self._solver.setup(P_csc, np.zeros(5 * self.N), A_csc, -inf, inf, verbose=False, polishing=False,
                               **self.params.solver_settings())
        self._weights_key, self._sides = None, None   # P (Riccati) changed: Px, Ax at the next solve
        if previous is None or not (np.array_equal(previous.s_star, s_star)
                                    and np.array_equal(previous.a_star, a_star)):
            self.arrival = 0
        self.phase = self.params.reference if at_speed else 'direct'
        self.law, self.law_age = law, 0
        return law

    def reached(self, s) -> bool:
        """Whether s is within tolerance of the current s*."""
        if self.law is None:
            return False
        return bool(np.all(np.abs(np.asarray(s, dtype=float) - self.law.s_star) <= self.tolerance))

    def command(self, s, a_prev: Optional[float] = None) -> Tuple[np.ndarray, bool]:
        """(a, reached) for state s: a* when reached, else the plan's first action or a fallback.

        a_prev : the command applied last period (R_Δ's a_{−1}); None: this tracker's last one.
        """
        if self.law is None:
            raise RuntimeError('no model: call set_model first')
        s = np.asarray(s, dtype=float)
        self.phase_counts[self.phase] += 1
        self.plan_age += 1
        self.arrival -= 1
        law, age, self.law_age = self.law, self.law_age, self.law_age + 1   # age: a steady motion's j
        a_prev = self.last_command if a_prev is None else float(a_prev)
        held = a_prev if a_prev is not None and math.isfinite(a_prev) else None
        if law.drift is None and self.reached(s):
            a_star = float(np.clip(law.a_star[0], self.a_min, self.a_max))
            s1 = self._next(s, a_star, held)   # and a period of braking after it, held back by the lag
            s2 = self._next(s1, self.a_min if s1[1] > 0 else self.a_max, a_star)
            if all(stoppable(x, law.braking, self.box_lo[0], self.box_hi[0]) for x in (s1, s2)):
                return self._out(a_star), True
            self.counts['a_star_withheld'] += 1
        if not np.all(np.isfinite(s)):
            self.counts['non_finite_state'] += 1
            return self._fallback(), False
        a = self._solve(s, law.a_ref if held is None else held, age)
        return (self._fallback() if a is None else self._out(a)), False

    def _next(self, s: np.ndarray, a: float, held: Optional[float]) -> np.ndarray:
        """The model's s' after command a at s, the command ``held`` before it mixed in by κ."""
        law = self.law
        b = (law.B_lo if a < law.a_star[0] else law.B_hi)[:, 0]
        mixed = a if held is None else (1.0 - law.lag) * a + law.lag * held
        return law.f + law.A @ (s - law.s_star) + b * (mixed - law.a_star[0])

    def _solve(self, s: np.ndarray, a_prev: float, j: int = 0) -> Optional[float]:
        law, p, N = self.law, self.params, self.N
        t0 = time.perf_counter()
        W, k_a = self._state_weights(s)
        update = {}
        r = self._action_weights(k_a)
        if k_a != self._weights_key:             # a refactorisation: only when the weights move
            update['Px'] = self._hessian(W, p.R_delta, r)[self._P_pattern[0], self._P_pattern[1]]
            self._weights_key = k_a
        sides = self._guess_sides(a_prev)
        Bs = [law.B_lo if lo else law.B_hi for lo in sides]
        if sides != self._sides:
            Ax = self._constraint_matrix(law.A, Bs, law.braking, law.lag)
            update['Ax'] = Ax[self._A_pattern[0], self._A_pattern[1]]
            self._sides = sides
        q = np.zeros(5 * N)
        d = np.zeros(2) if law.drift is None else law.drift   # a steady motion's reference moves
        q[self._iS] = np.concatenate([-2.0 * w @ (law.s_star + (j + k) * d) for k, w in enumerate(W, 1)])
        q[self._iU] = -2.0 * r * law.a_ref
        q[2 * N] -= 2.0 * p.R_delta * a_prev
        q[self._iE] = p.slack_weight
        rhs = np.concatenate([law.f - law.A @ law.s_star - b[:, 0] * law.a_star[0] for b in Bs])
        rhs[:2] += law.A @ s + law.lag * Bs[0][:, 0] * a_prev
        inf = np.full(2 * N, np.inf)
        lo = np.r_[rhs, np.tile(self.box_lo, N), -inf, np.zeros(2 * N), np.full(N, self.a_min)]
        env = self._envelope(law.braking)
        hi = np.r_[rhs, inf, np.tile(self.box_hi, N), inf, np.full(N, self.a_max),
                   np.repeat(env[1], N), np.repeat(env[3], N)]
        lo = np.r_[lo, np.full(hi.size - lo.size, -np.inf)]
        self._solver.update(q=q, l=lo, u=hi, **update)
        res = self._solver.solve(raise_error=False)
        self.solve_times.append(time.perf_counter() - t0)
        self.iterations.append(res.info.iter)
        status = status_name(res.info.status_val)
        x = None if res.x is None else np.asarray(res.x, dtype=float)
        if status != 'solved' or x is None or not np.all(np.isfinite(x)):
            self.counts[status if status != 'solved' else 'non_finite_result'] += 1
            return None
        self.counts['solved'] += 1
        if 0 < k_a < N and np.any(np.abs(x[2 * k_a - 2:2 * k_a] - law.s_star) > self.tolerance):
            self.arrival = k_a + 1               # not reachable this soon: the arrival slips a period
        self.plan, self.plan_age = np.clip(x[self._iU], self.a_min, self.a_max), 0
        return float(self.plan[0])

    def _guess_sides(self, a_prev: float) -> tuple:
        """Per step, whether a_k lies below a* (B_lo) or not (B_hi): from the last plan, shifted."""
        a_star = self.law.a_star[0]
        if self.plan is None:
            return (a_prev < a_star,) * self.N
        rest = self.plan[min(self.plan_age, self.plan.size):]
        guess = np.r_[rest, np.full(self.N - rest.size, rest[-1] if rest.size else a_prev)]
        return tuple(bool(a < a_star) for a in guess)

    def _fallback(self) -> np.ndarray:
        """The last plan's action for this period, or the safe command once the plan is used up."""
        if self.plan is not None and self.plan_age < self.plan.size:
            self.counts['reused_plan'] += 1
            return self._out(float(self.plan[self.plan_age]))
        self.plan = None
        self.counts['safe_command'] += 1
        return self._out(float(self.safe_command))

    def _out(self, a: float) -> np.ndarray:
        self.last_command = a
        return np.array([a])

    def solve_time_summary(self) -> Tuple[float, float]:
        """(mean, p99) of the recorded solve times [s]."""
        return time_summary(self.solve_times)
