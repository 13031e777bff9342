"""The controller's settings, without rclpy: the controller node's parameters and their validation.

One field is one parameter of blimp_controller_node (``runup.<field>``: ``control.lqr.RunupParams``).
The node declares them (``nodes.common.declare_config``); the numpy closed loop reads the same
params file into the same dataclass (``bag.settings.controller_settings``), so both run the
tracker and supervisor of the same settings.
"""
from dataclasses import dataclass, field, replace

import numpy as np

from blimp_learning.control.integral import IntegralParams, IntegralTracker
from blimp_learning.control.lqr import (
    DEFAULT_Q,
    DEFAULT_R,
    DEFAULT_TOLERANCE,
    LQRTracker,
    RunupParams,
    validate_weights,
    weight_matrix,
)
from blimp_learning.control.mpc import MPCTracker
from blimp_learning.control.mpc_params import MPCParams
from blimp_learning.params.rules import box_checks, timer_period

N_STATES, N_ACTIONS = 2, 1
CONTROLLERS = ('lqr', 'mpc')
DT_MATCH = 1e-6   # relative: the Jacobians carry the learner's configured dt, a number like ours


@dataclass
class ControllerConfig:
    """Parameters of the controller node (SI units)."""

    Q: tuple = DEFAULT_Q
    R: tuple = DEFAULT_R
    tolerance: tuple = DEFAULT_TOLERANCE
    x_lo: tuple = (-1.0, -0.6, -1.0)
    x_hi: tuple = (1.0, 0.6, 1.0)
    safe_command: float = 0.0
    model_timeout: float = 10.0
    state_timeout: float = 1.0
    diagnostics_period: float = 1.0
    warn_period: float = 5.0
    # Targets at speed and recovery: parameters runup.<field> (control.lqr.RunupParams); the box
    # is x_lo/x_hi's state part, dt the state period of the design acceleration.
    dt: float = 0.25
    runup: RunupParams = field(default_factory=RunupParams)
    # 'lqr': LQRTracker with its run-up phases; 'mpc': the constrained MPC (control.mpc, mpc.<field>).
    controller: str = 'mpc'
    mpc: MPCParams = field(default_factory=MPCParams)
    # Integral action on the height error at targets at rest (control.integral, integral.<field>):
    # the nominal model made offset-free, the baseline to learning. gain 0: off.
    integral: IntegralParams = field(default_factory=IntegralParams)
    # Wall s between looks at the publishers of the state and the learner's topics; 0: off.
    source_check_period: float = 1.0

    def weights(self) -> tuple:
        """The matrices (Q, R) of parameters Q and R; ValueError naming a wrong size."""
        return weight_matrix(self.Q, N_STATES, 'Q'), weight_matrix(self.R, N_ACTIONS, 'R')

    def tracker(self):
        """The tracker of these settings; ValueError naming a bad one.

        LQRTracker or MPCTracker, wrapped in an IntegralTracker when ``integral.gain`` > 0.
        """
        if self.controller == 'mpc':
            tracker = MPCTracker(self.mpc, self.tolerance, Q=self.Q, R=self.R, dt=self.dt,
                                 box_lo=self.x_lo[:N_STATES], box_hi=self.x_hi[:N_STATES],
                                 safe_command=self.safe_command)
        else:
            tracker = LQRTracker(*self.weights(), self.tolerance, runup=self.runup, dt=self.dt,
                                 box_lo=self.x_lo[:N_STATES], box_hi=self.x_hi[:N_STATES])
        if self.integral.gain > 0:
            return IntegralTracker(tracker, self.integral, self.dt, self.x_lo[N_STATES], self.x_hi[N_STATES])
        return tracker

    def matches_dt(self, dt: float) -> bool:
        """Whether a model of state period ``dt`` [s] is one of this controller's ``dt``."""
        return abs(dt - self.dt) <= DT_MATCH * self.dt

    def supervisor_settings(self) -> tuple:
        """``control.supervisor.Supervisor``'s arguments: the tracker, box, safe command, model timeout."""
        return self.tracker(), self.x_lo, self.x_hi, self.safe_command, self.model_timeout

    def validate(self) -> 'ControllerConfig':
        """Raise ValueError naming the first bad parameter; return self."""
        Qm, Rm = self.weights()
        try:
            validate_weights(Qm, Rm, N_STATES, N_ACTIONS)
        except ValueError as exc:
            raise ValueError(f'parameter {exc}') from exc
        lo, hi = np.asarray(self.x_lo), np.asarray(self.x_hi)
        checks = [   # in order, each only once the ones before it hold
            ('tolerance', lambda: len(self.tolerance) == N_STATES and min(self.tolerance) > 0,
             f'must be {N_STATES} positive values'),
            ('x_lo', lambda: lo.size == N_STATES + N_ACTIONS, f'must have {N_STATES + N_ACTIONS} values'),
            ('x_hi', lambda: hi.size == lo.size, f'must have {N_STATES + N_ACTIONS} values'),
            *box_checks(lo, hi, 'targets outside it are refused'),
            ('safe_command', lambda: -1.0 <= self.safe_command <= 1.0, 'must be in [-1, 1]'),
            ('model_timeout', lambda: self.model_timeout > 0, 'must be positive'),
            ('state_timeout', lambda: self.state_timeout > 0, 'must be positive'),
            timer_period('diagnostics_period', self.diagnostics_period),
            ('warn_period', lambda: self.warn_period >= 0, 'must be non-negative'),
            timer_period('source_check_period', self.source_check_period, off=True),
            ('controller', lambda: self.controller in CONTROLLERS,
             f'must be one of {", ".join(CONTROLLERS)}'),
        ]
        for name, ok, why in checks:
            if not ok():
                raise ValueError(f'parameter {name}: {why}')
        try:   # the tracking settings (all of them, run-up on or off): the core names the one at fault
            replace(self, runup=replace(self.runup, enabled=True), controller='lqr').tracker()
        except ValueError as exc:
            raise ValueError(f'parameter {exc}') from exc
        self.mpc.validate()
        try:
            self.integral.validate()
        except ValueError as exc:
            raise ValueError(f'parameter {exc}') from exc
        return self
