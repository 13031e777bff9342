"""blimp_controller_node: LQR tracking of the learner's target, one command per state.

Subscribes /blimp/state, /blimp/learner/target and /blimp/learner/jacobians; the pairing of
target and Jacobians, the model's ageing and the fallback are ``control.supervisor``'s, the law
``control.lqr.LQRTracker``'s; publishes /blimp/motor_cmd on every state message. A missing,
stale, non-finite or uncontrollable model gives the safe command and a WARN on /diagnostics; so
does a stalled state stream (watched on the steady clock, since under sim time a stalled sim
also stops the clock). Targets at speed are approached from a run-up point and a state far
outside the box is steered back (``runup`` and the parameters after it; the law is
``control.lqr``'s); the phase is on /diagnostics. With more than one publisher on the state or
the learner's topics (``source_watch``, every ``source_check_period``) it publishes the safe
command until one remains.

Started as a process (``main``), the node imports python-control on a thread once its first
command is out, so that neither the first command nor the first model's law waits for it.
"""
import json
import threading
from collections import Counter
from dataclasses import asdict

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from blimp_learning.control.config import N_ACTIONS, N_STATES, ControllerConfig
from blimp_learning.control.lqr import RENAMED, python_control
from blimp_learning.control.supervisor import Supervisor
from blimp_learning.ros import msgs
from blimp_learning.ros.parameters import (
    LATCHED_QOS,
    STATE_QOS,
    RateLimitedLog,
    declare_config,
    diagnostic_array,
    run,
    status,
)
from blimp_learning.ros.source_watch import SourceWatch


class ControllerNode(Node):
    """Tracks the learner's target with LQR; falls back to the safe command."""

    def __init__(self, preload_control: bool = False, **kwargs):
        super().__init__('blimp_controller_node', **kwargs)
        self._preload = preload_control
        self.config = declare_config(self, ControllerConfig, on_change=self._apply,
                                     read_only=('diagnostics_period', 'source_check_period'),
                                     renamed=RENAMED)
        self.log = RateLimitedLog(self.get_logger(), self.config.warn_period)
        self.supervisor = Supervisor(*self.config.supervisor_settings(), warn=self.log.warn)
        self.counts: Counter = self.supervisor.counts
        self._last_state_wall = None
        self._stalled = False
        self.cmd_pub = self.create_publisher(Float64MultiArray, 'blimp/motor_cmd', STATE_QOS)
        self._command_msg = msgs.CommandMessage()   # one message, its data set per state
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.state_sub = self.create_subscription(Odometry, 'blimp/state', self.on_state, STATE_QOS, raw=True)
        learner_subs = [
            self.create_subscription(Float64MultiArray, 'blimp/learner/target', self.on_target, LATCHED_QOS),
            self.create_subscription(Float64MultiArray, 'blimp/learner/jacobians', self.on_jacobians,
                                     LATCHED_QOS)]
        # One state source and one learner: with more, the safe command (docs/security.md).
        self.sources = (SourceWatch(self, [self.state_sub, *learner_subs],
                                    'blimp_learning/controller/sources', self.config.source_check_period,
                                    self._on_sources, self.diag_pub)
                        if self.config.source_check_period > 0 else None)
        self._steady = steady = Clock(clock_type=ClockType.STEADY_TIME)   # one, not one per state
        self.create_timer(0.1, self.watch_state, clock=steady)
        self.create_timer(self.config.diagnostics_period, self.publish_diagnostics, clock=steady)

    def _apply(self, config: ControllerConfig, changed: frozenset = frozenset()) -> None:
        self.config = config
        self.log.period = config.warn_period
        self.supervisor.configure(*config.supervisor_settings())

    # The supervisor's state, read by tests and diagnostics.
    tracker = property(lambda self: self.supervisor.tracker)
    model_seq = property(lambda self: self.supervisor.model_seq)
    model_stamp = property(lambda self: self.supervisor.model_stamp)
    fallback = property(lambda self: self.supervisor.fallback)

    def _on_sources(self, guard, changes) -> None:
        # Targets and Jacobians that came before the look at the graph may be the other learner's:
        # forget them and the model; the learner republishes its target every cycle.
        if changes and self._learner_intruded():
            self.supervisor.forget()

    def _learner_intruded(self) -> bool:
        return self.sources is not None and any(
            t != self.state_sub.topic_name for t in self.sources.guard.intrusions)

    def _sources_problem(self) -> str:
        """'state_sources' or 'learner_sources' while that input has more than one publisher."""
        if self.sources is not None and self.sources.guard.intruded(self.state_sub.topic_name):
            return 'state_sources'
        return 'learner_sources' if self._learner_intruded() else ''

    # --- callbacks ---------------------------------------------------------------------------

    def on_target(self, msg: Float64MultiArray) -> None:
        """Hand the target to the supervisor (kept under its model_seq, paired with Jacobians)."""
        self.counts['received_target'] += 1
        try:
            t, seq, s_star, a_star = msgs.target_from_msg(msg, N_STATES, N_ACTIONS)
        except ValueError as exc:
            self.supervisor.reject('target', exc)
            return
        if self._learner_intruded():
            self.counts['ignored_target'] += 1
            return
        self.supervisor.on_target(t, seq, s_star, a_star)

    def on_jacobians(self, msg: Float64MultiArray) -> None:
        """Hand the Jacobians to the supervisor (kept under their model_seq, paired with a target)."""
        self.counts['received_jacobians'] += 1
        try:
            t, seq, dt, A, B, f, f_ends, braking = msgs.jacobians_from_msg(msg, N_STATES, N_ACTIONS)
        except ValueError as exc:
            self.supervisor.reject('jacobians', exc)
            return
        if self._learner_intruded():
            self.counts['ignored_jacobians'] += 1
            return
        if not self.config.matches_dt(dt):
            # A model of another period steers wrongly (B and the run-up scale with dt): refuse it.
            self.counts['rejected_jacobians_dt'] += 1
            if self.fallback != 'dt_mismatch':
                self.get_logger().error(f'Jacobians for dt {dt:g} s, but parameter dt is '
                                        f'{self.config.dt:g} s: model refused (configure the learner '
                                        'and controller alike)')
            self.supervisor.model_seq, self.supervisor.fallback = None, 'dt_mismatch'
            return
        self.supervisor.on_jacobians(t, seq, A, B, f, f_ends, braking)

    def on_state(self, msg: bytes) -> None:
        """Publish one command for this state: the LQR action, or the safe command."""
        self.counts['received_state'] += 1
        try:
            t, s = msgs.state_from_cdr(msg)
        except ValueError as exc:
            self.supervisor.reject('state', exc)
            return
        self._last_state_wall, self._stalled = self._steady.now(), False
        a = self.command_for(s)
        self.cmd_pub.publish(self._command_msg(a))
        self.counts['commands'] += 1
        if self._preload:
            self._preload = False
            threading.Thread(target=python_control, name='import-control', daemon=True).start()

    def command_for(self, s: np.ndarray) -> np.ndarray:
        """The action for state s under the current model, or the safe command with its reason."""
        now = self.get_clock().now().nanoseconds * 1e-9
        return self.supervisor.command(now, s, self._sources_problem())

    def watch_state(self) -> None:
        """Once the state stream stalls, command the safe action (and say so)."""
        if self._last_state_wall is None or self._stalled:
            return
        age = (self._steady.now() - self._last_state_wall).nanoseconds * 1e-9
        if age > self.config.state_timeout:
            self._stalled = True
            self.counts['state_stalls'] += 1
            self.log.warn('state_stalled', f'no state for {age:.1f} s: safe command')
            self.cmd_pub.publish(msgs.command_to_msg(self.config.safe_command))

    def publish_diagnostics(self) -> None:
        """Controller health on /diagnostics."""
        problem = 'state_stalled' if self._stalled else self.fallback
        level = 'ERROR' if problem == 'dt_mismatch' else 'WARN' if problem else 'OK'
        values = {'model_seq': self.model_seq, 'fallback': problem or 'none', 'phase': self.tracker.phase,
                  **self.counts, **{f'phase_{k}': v for k, v in self.tracker.phase_counts.items()},
                  # The settings in effect, so that a bag says how its run was tracked (blimp eval).
                  'config': json.dumps(asdict(self.config))}
        if hasattr(self.tracker, 'solve_time_summary'):   # the MPC: its solves and their cost
            mean, p99 = self.tracker.solve_time_summary()
            values.update({f'mpc_{k}': v for k, v in self.tracker.counts.items()},
                          solve_ms_mean=f'{1e3 * mean:.3f}', solve_ms_p99=f'{1e3 * p99:.3f}')
        self.diag_pub.publish(diagnostic_array(
            self, status('blimp_learning/controller', level, problem or 'tracking', values)))


def main(args=None) -> int:
    """Entry point: blimp_controller_node --ros-args --params-file config/controller.yaml."""
    return run(lambda: ControllerNode(preload_control=True), args, prog='blimp_controller_node')


if __name__ == '__main__':
    raise SystemExit(main())
