"""The MPC's settings, ``mpc.<field>`` of the controller's parameters (control/mpc.py uses them)."""
import math
from dataclasses import dataclass

REFERENCES = ('arrival', 'every_step')
#: Settings OSQP takes after setup; a change of any other field rebuilds the QP.
MAX_HORIZON = 200   # steps (50 s at 0.25 s); the QP's matrices are built dense
SOLVER_FIELDS = ('max_iter', 'time_limit', 'eps_abs', 'eps_rel', 'warm_start')
#: [s] OSQP's time limit on sim time (the demo's lockstep graph, the numpy loop): there a solve past
#: ``time_limit`` only made a run depend on the machine's load (the closed-loop test's two runs of
#: one seed parted at a timed-out solve); iterations (``max_iter``) still bound it.
SIM_TIME_LIMIT = 10.0


@dataclass(frozen=True)
class MPCParams:
    """The MPC's settings: the controller's parameters ``mpc.<field>`` (module docstring).

    horizon : N steps, N·dt ≥ 3 s: the blimp needs 3 s to stop from 0.3 m/s upward, 4.5 s from 0.5;
        the default 10 s also holds a stop, a run-up across the room and the arrival.
    R_delta : weight of (a_k − a_{k−1})². slack_weight : ρ, linear and quadratic, per slack.
    reference : 'arrival' or 'every_step', for targets at speed; min_speed : |ḣ*| [m/s] up to
        which a target is at rest. arrival_scale : > 1 lengthens the predicted run.
    arrival_weight : the cost of one tolerance of error at the planned arrival.
    R_away : R's share on a target at speed's actions other than the arrival's (R on the arrival's).
    motor_lag : the motor's time constant τ [s] the plan allows for (step k's thrust (1 − κ) a_k + κ a_{k−1},
        κ = linear.lag_share(τ, dt)); 0: none. The default, one period, is for a motor not measured.
    max_iter, time_limit [s], eps_abs, eps_rel, warm_start : OSQP's settings.
    """

    horizon: int = 40
    R_delta: float = 0.5
    slack_weight: float = 1000.0
    reference: str = 'arrival'
    min_speed: float = 0.1
    arrival_scale: float = 1.5
    arrival_weight: float = 3.0
    # Measured (numpy loop, 4 seeds x both blimps, 300 s, sim time): R_away 1 (R on every step)
    # put the run-up off period after period; 0 reached 79-80 % of the targets with 1 contact per
    # blimp and up to 2.2 % outside; 0.025 reached 90 %, 0 contacts, at most 0.83 % outside; 0.1: 83 %, 2.
    R_away: float = 0.025
    motor_lag: float = 0.25
    max_iter: int = 4000
    time_limit: float = 0.05
    eps_abs: float = 1e-3   # OSQP's default; 1e-4 reached no more targets at 3x the p99 iterations
    eps_rel: float = 1e-3
    warm_start: bool = True

    def validate(self) -> 'MPCParams':
        """Raise ValueError naming the first bad field (``parameter mpc.<field>: ...``); return self."""
        def positive(v):
            return isinstance(v, (int, float)) and math.isfinite(v) and v > 0

        def non_negative(v):
            return isinstance(v, (int, float)) and math.isfinite(v) and v >= 0

        checks = [
            ('horizon', isinstance(self.horizon, int) and 2 <= self.horizon <= MAX_HORIZON,
             f'must be an integer in [2, {MAX_HORIZON}] (the QP grows with its square)'),
            ('R_delta', non_negative(self.R_delta), 'must be finite and non-negative'),
            ('slack_weight', positive(self.slack_weight), 'must be positive and finite'),
            ('reference', self.reference in REFERENCES, f'must be one of {list(REFERENCES)}'),
            ('min_speed', non_negative(self.min_speed), 'must be finite and non-negative'),
            ('arrival_scale', positive(self.arrival_scale), 'must be positive and finite'),
            ('arrival_weight', positive(self.arrival_weight), 'must be positive and finite'),
            ('R_away', non_negative(self.R_away) and self.R_away <= 1, 'must be in [0, 1]'),
            ('motor_lag', non_negative(self.motor_lag), 'must be finite and non-negative [s]'),
            ('max_iter', isinstance(self.max_iter, int) and self.max_iter >= 1, 'must be an integer >= 1'),
            ('time_limit', positive(self.time_limit), 'must be positive and finite [s]'),
            ('eps_abs', non_negative(self.eps_abs), 'must be finite and non-negative'),
            ('eps_rel', non_negative(self.eps_rel) and self.eps_abs + self.eps_rel > 0,
             'must be finite and non-negative, and not 0 with eps_abs 0'),
        ]
        for name, ok, why in checks:
            if not ok:
                raise ValueError(f'parameter mpc.{name}: {why}')
        return self

    def solver_settings(self) -> dict:
        """OSQP's settings of these parameters."""
        return dict(max_iter=self.max_iter, time_limit=self.time_limit, eps_abs=self.eps_abs,
                    eps_rel=self.eps_rel, warm_starting=self.warm_start)
