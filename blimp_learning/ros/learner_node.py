"""blimp_learner_node: pairs transitions, refits the MOGP every retrain_period, publishes targets.

Subscribes /blimp/state and /blimp/motor_cmd; every ``retrain_period`` (node clock: sim time
with use_sim_time) runs ``learner.OnlineLearner.cycle`` and publishes /blimp/learner/target and
/blimp/learner/jacobians (same model_seq, transient_local), /diagnostics and, with ``model_map``,
blimp/learner/model_map (the model's uncertainty as an image). On the robot the
cycle runs on a worker thread so state callbacks keep flowing during a fit; with
``inline_cycle`` (lockstep runs, tests) it runs in the timer callback, which makes runs
reproducible. The learner state (active set and params) is saved to ``model_path`` on shutdown
and every ``save_period``; ``load_path`` resumes from such a file. With more than one publisher
on the state or the command (``source_watch``, every ``source_check_period``) it pairs nothing
until one remains. A goal height on blimp/goal (geometry_msgs/PointStamped, z in the state's frame;
NaN cancels) puts the learner in goal mode (``OnlineLearner.set_goal``): it publishes the
linearisation at the goal's equilibrium at once and every cycle, until a cancel or ``goal_timeout``.
"""
import json
import threading
import time
from collections import Counter, deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, fields

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Float64MultiArray, Header

from blimp_learning.contract import CONTACT, GOAL, STATE_FRAME, contact_of, relative
from blimp_learning.evaluation.model_map import ViableLattice, model_map
from blimp_learning.online.config import RECONFIGURABLE, RENAMED, LearnerConfig, LearnerNodeConfig
from blimp_learning.online.learner import OnlineLearner
from blimp_learning.online.reports import CycleReport, Publication, gain_text
from blimp_learning.online.transitions import TransitionPairer
from blimp_learning.ros import msgs
from blimp_learning.ros.parameters import (
    LATCHED_QOS,
    STATE_QOS,
    ConfigError,
    RateLimitedLog,
    declare_config,
    diagnostic_array,
    read_only_fields,
    run,
    status,
)
from blimp_learning.ros.source_watch import SourceWatch

#: Read once at start-up (the pairer, buffers, model and timers are built from them): the
#: learner's settings it cannot reconfigure, and the node's marked read-only.
FIXED_AT_START = tuple(f.name for f in fields(LearnerConfig) if f.name not in RECONFIGURABLE) \
    + read_only_fields(LearnerNodeConfig)


class LearnerNode(Node):
    """The online learner: a thin shell over TransitionPairer and OnlineLearner."""

    def __init__(self, **kwargs):
        super().__init__('blimp_learner_node', **kwargs)
        self.config = declare_config(self, LearnerNodeConfig, on_change=self._on_change,
                                     read_only=FIXED_AT_START,
                                     renamed={old: new for old, (new, _) in RENAMED.items()})
        c = self.config
        self.log = RateLimitedLog(self.get_logger(), c.warn_period)
        self.received: Counter = Counter()     # messages per topic, valid or not
        self.pairer = TransitionPairer(c.dt, c.dt_tolerance, c.x_lo, c.x_hi, c.n_actions)
        self.learner = OnlineLearner(c.learner_settings(), retrain_period=c.retrain_period)
        if c.load_path:
            try:
                self.learner.restore(c.load_path)
            except ValueError as exc:
                raise ConfigError(f'parameter load_path: {exc}') from exc
            self.get_logger().info(f'resumed from {c.load_path}: {len(self.learner.active)} points')
        self.pending: deque = deque(maxlen=c.buffer_size)   # transitions waiting for the next cycle
        self.last_report = CycleReport(t=0.0, active_set_size=len(self.learner.active))
        self.last_publication = None
        self.best_gain = float('nan')          # of the last selection
        self.map_prior_std = float('nan')      # ḣ's prior std: the top of the model map's colour bar
        self.viable = None   # a boolean grid over the (h, ḣ) box: the map hatches its False cells
        self._viable = ViableLattice()
        self.cycles = 0
        self._lock = threading.Lock()          # one cycle (or save) at a time
        self._pool = None if c.inline_cycle else ThreadPoolExecutor(max_workers=1)
        self._future = None
        self._last_save = time.monotonic()
        self.target_pub = self.create_publisher(Float64MultiArray, 'blimp/learner/target', LATCHED_QOS)
        self.jac_pub = self.create_publisher(Float64MultiArray, 'blimp/learner/jacobians', LATCHED_QOS)
        self.map_pub = self.create_publisher(Image, 'blimp/learner/model_map', 1)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Before the state's: a contact and the state that ends its period arrive together in lockstep.
        self.create_subscription(Header, relative(CONTACT), self.on_contact, STATE_QOS)
        subs = [self.create_subscription(Odometry, 'blimp/state', self.on_state, STATE_QOS, raw=True),
                self.create_subscription(Float64MultiArray, 'blimp/motor_cmd', self.on_command, STATE_QOS)]
        # One state source and one commander, or the transitions would mix two vehicles: pair nothing.
        self.sources = (SourceWatch(self, subs, 'blimp_learning/learner/sources', c.source_check_period,
                                    self._on_sources, self.diag_pub)
                        if c.source_check_period > 0 else None)
        self._queued = 0                       # transitions ever queued
        self._queued_at_clean_check = 0        # of them, queued before the last look with one source each
        self.create_subscription(PointStamped, relative(GOAL), self.on_goal, STATE_QOS)
        self.mode = 'explore'                  # of the last cycle or goal: what the log last said
        self._config_text = None               # (its fields, its JSON) for the status (_config_json)
        self.create_timer(c.retrain_period, self.on_timer)
        self.create_timer(1.0, self.maybe_save, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_change(self, config: LearnerNodeConfig, changed: frozenset = frozenset()) -> None:
        # Only fields outside FIXED_AT_START change here (ROS refuses the read-only ones).
        with self._lock:
            self.learner.reconfigure(config)
        self.config = config
        self.log.period = config.warn_period

    # --- callbacks ---------------------------------------------------------------------------

    def _holding(self) -> bool:
        return self.sources is not None and self.sources.guard.holding

    def _on_sources(self, guard, changes) -> None:
        """On an intrusion, drop the transitions queued since the last clean look; pair afresh after.

        Those still pending only: a cycle that ran in between (up to one check period) has them.
        """
        if changes:
            self.pairer.reset()
        if not guard.holding:
            self._queued_at_clean_check = self._queued
        elif changes:
            dropped = 0
            while dropped < self._queued - self._queued_at_clean_check:
                try:
                    self.pending.pop()   # the newest; the worker thread may be draining the oldest
                except IndexError:
                    break
                dropped += 1
            self.pairer.rejected['sources'] += dropped
            self._queued_at_clean_check = self._queued

    def on_command(self, msg: Float64MultiArray) -> None:
        """Hold the command applied from now on (zero-order hold)."""
        self.received['command'] += 1
        if self._holding():
            self.pairer.rejected['sources'] += 1
            return
        try:
            a = msgs.command_from_msg(msg, self.config.n_actions)
        except ValueError as exc:
            self.pairer.rejected['bad_command'] += 1
            self.log.warn('bad_command', str(exc))
            return
        self.pairer.on_command(a)

    def on_contact(self, msg: Header) -> None:
        """A wall contact: the transition ending at its stamp is not the free dynamics."""
        self.received['contact'] += 1
        if self.pairer.on_contact(contact_of(msg)) and self.pending:   # it came after its state
            self.pending.pop()
            self._queued -= 1

    def on_state(self, msg: bytes) -> None:
        """Pair the state with the previous one; queue the transition for the next cycle."""
        self.received['state'] += 1
        try:
            t, s = msgs.state_from_cdr(msg)
        except ValueError as exc:
            self.pairer.rejected['non_finite'] += 1
            self.pairer.reset()
            self.log.warn('bad_state', str(exc))
            return
        if self._holding():
            self.pairer.rejected['sources'] += 1
            return
        before = sum(self.pairer.rejected.values())
        refused = bool(self.pairer.period_error)
        tr = self.pairer.on_state(t, s)
        if self.pairer.period_error and not refused:
            # The few transitions paired before the period could be judged go too.
            self.pending.clear()
            self.get_logger().error(self.pairer.period_error)
            self.diag_pub.publish(diagnostic_array(self, self._status(self.last_report)))
            return
        if refused and not self.pairer.period_error:
            self.get_logger().info(f'the state period agrees with dt again '
                                   f'({self.pairer.measured_period:.4g} s)')
        if tr is not None:
            self.pending.append(tr)
            self._queued += 1
        elif sum(self.pairer.rejected.values()) > before:
            reason = max(self.pairer.rejected, key=self.pairer.rejected.get)
            self.log.warn('rejected_transition', f'rejected so far: {dict(self.pairer.rejected)} '
                          f'(most: {reason})')

    def on_goal(self, msg: PointStamped) -> None:
        """A goal height (z; NaN cancels): flown from now, on the worker thread if the cycle runs there."""
        self.received['goal'] += 1
        if msg.header.frame_id not in ('', STATE_FRAME):
            self.log.warn('goal_frame', f'goal in frame {msg.header.frame_id!r}: its z is read as the '
                          f'height in the state\'s frame {STATE_FRAME}')
        t = self.get_clock().now().nanoseconds * 1e-9
        if self._pool is None:
            self._goal(float(msg.point.z), t)
        else:   # after a running cycle, in order: the learner is one caller's
            self._pool.submit(self._goal, float(msg.point.z), t)

    def _goal(self, z: float, t: float) -> None:
        try:
            with self._lock:
                before = self.learner.goal
                pub, warning = self.learner.set_goal(z, t)
                goal, trim = self.learner.goal, self.learner.trim
        except Exception as exc:  # noqa: BLE001 -- never out of a callback (or lost in a future)
            self.learner.counts['goal_failed'] += 1
            self.get_logger().error(f'goal {z!r} failed: {exc!r}')
            return
        if warning:
            self.log.warn('goal_clipped', warning)
        if goal is None:
            if before is not None:
                self.get_logger().info(f'goal {before.h:g} m cancelled: exploring')
            self.mode = 'explore'
            return
        if before is None or before.h != goal.h:
            self.get_logger().info(f'goal {goal.h:g} m: trim {trim:.3f} by the '
                                   f'{"learned" if self.learner.steers() else "nominal"} model')
        self.mode = 'goal'
        self._send(self.get_clock().now().nanoseconds * 1e-9, pub)

    def _send(self, now: float, pub: Publication) -> None:
        """Publish the target and the Jacobians of one publication (same model_seq and stamp)."""
        self.last_publication = pub
        self.target_pub.publish(msgs.target_to_msg(now, pub.model_seq, pub.s_star, pub.a_star))
        self.jac_pub.publish(msgs.jacobians_to_msg(now, pub.model_seq, self.config.dt, pub.A, pub.B,
                                                   pub.f, pub.f_ends, pub.braking))

    def on_timer(self) -> None:
        """Run one learner cycle, inline or on the worker thread (skipped if one is running)."""
        t = self.get_clock().now().nanoseconds * 1e-9
        if self._pool is None:
            self._cycle_and_publish(t)
            return
        if self._future is not None and not self._future.done():
            self.learner.counts['cycles_skipped_busy'] += 1
            return
        self._future = self._pool.submit(self._cycle_and_publish, t)

    def _cycle(self, t: float):
        with self._lock:
            while self.pending:
                self.learner.observe(self.pending.popleft())
            return self.learner.cycle(t)

    def _cycle_and_publish(self, t: float) -> None:
        try:
            self._publish(*self._cycle(t))
        except Exception as exc:  # noqa: BLE001 -- never out of a callback (or lost in a future)
            self.learner.counts['cycle_failed'] += 1
            self.get_logger().error(f'learner cycle failed: {exc!r}')
            report = CycleReport(t=t, active_set_size=len(self.learner.active), model_ok=False,
                                 reason=f'cycle failed: {exc!r}', counts=self.learner.counts.copy())
            self.diag_pub.publish(diagnostic_array(self, self._status(report, 'ERROR')))

    def _publish(self, pub: Publication, report: CycleReport) -> None:
        self.cycles += 1
        self.last_report = report
        if np.isfinite(report.best_gain):
            self.best_gain = report.best_gain
        now = self.get_clock().now().nanoseconds * 1e-9
        if pub is not None:
            self._send(now, pub)
        if report.mode != self.mode:   # a goal that timed out (a new one or a cancel: on_goal says so)
            self.get_logger().info(report.reason if report.mode == 'explore' else f'mode {report.mode}')
            self.mode = report.mode
        if report.problem:   # no INFO-only failures: a learner that cannot learn says so at ERROR
            self.log.error('cannot learn', report.problem)
        elif not report.model_ok:
            self.log.warn('model', self._cycle_line(report))
        elif report.refit or report.converged:   # the line only for a cycle that says it
            self.get_logger().info(self._cycle_line(report))
        if self.config.model_map:
            self._publish_model_map(now)
        self.diag_pub.publish(diagnostic_array(self, self._status(report)))

    def _cycle_line(self, report: CycleReport) -> str:
        return (f'active set {report.active_set_size}, fit {report.fit_seconds * 1e3:.0f} ms, '
                f'NLL {report.nll:.2f}, best gain {gain_text(self.best_gain)}'
                + (f', {report.reason}' if report.reason else ''))

    def _publish_model_map(self, now: float) -> None:
        """The model's uncertainty over the box at the published target's action (``model_map``)."""
        pub = self.last_publication
        try:
            with self._lock:
                if pub is not None:   # the viable set hatched: at a new a*, else every few cycles
                    self.viable = self._viable(self.learner, pub.a_star)
                rgb, self.map_prior_std = model_map(
                    self.learner, None if pub is None else pub.a_star, None if pub is None else pub.s_star,
                    self.config.model_map_size, self.viable)
        except Exception as exc:  # noqa: BLE001 -- a picture must not stop the learner
            self.learner.counts['model_map_failed'] += 1
            self.log.warn('model_map_failed', f'model map: {exc!r}')
            return
        self.map_pub.publish(msgs.image_to_msg(now, rgb))

    def _status(self, report: CycleReport, level: str = ''):
        if not level:
            level = 'OK'
            if not report.model_ok:
                level = 'ERROR' if not self.learner.fitted else 'WARN'
            if self.pairer.period_error or report.problem:
                level = 'ERROR'
        values = {
            'model_seq': self.learner.model_seq, 'active_set_size': report.active_set_size,
            'fit_ms': round(report.fit_seconds * 1e3, 1), 'nll': report.nll,
            'best_gain': gain_text(self.best_gain), 'converged': report.converged,
            'held_out_rmse': ' '.join(f'{e:.4g}' for e in report.held_out_rmse),
            'nominal_held_out_rmse': ' '.join(f'{e:.4g}' for e in report.nominal_held_out_rmse),
            'transitions_accepted': self.pairer.accepted, 'buffer_size': len(self.learner.buffer),
            'posterior_size': report.n_posterior, 'sparse': report.sparse,
            'gp_weight': ' '.join(f'{w:.3f}' for w in report.gp_weight),
            'gp_residual': ' '.join('matched' if m else 'own' for m in report.gp_matched),
            # the guard's cross-validated squared error of the published model ÷ the nominal's, h ḣ
            'held_out_vs_nominal': ' '.join(f'{e:.3f}' for e in report.held_out_vs_nominal),
            'model_map_prior_std': self.map_prior_std,
            'change_statistic': report.change_statistic,
            'state_period': self.pairer.measured_period,
            # explore, or goal: its height and the trim holding it by the published model
            'mode': report.mode, 'goal_height': report.goal_h, 'trim': report.trim,
            'learning': self.config.learning,
            **{f'rejected_{k}': v for k, v in self.pairer.rejected.items()},
            **report.counts,
            # The settings in effect, so that a bag says how its run was configured (blimp eval).
            'config': self._config_json(),
        }
        message = (self.pairer.period_error or (report.problem and f'cannot learn: {report.problem}')
                   or report.reason or (f'goal {report.goal_h:g} m, trim {report.trim:.3f}'
                                        if report.mode == 'goal' else None)
                   or ('converged' if report.converged else 'learning'))
        return status('blimp_learning/learner', level, message, values)

    def _config_json(self) -> str:
        """The settings in effect as JSON, built again only when a value changed (asdict copies deeply)."""
        values = dict(vars(self.config))
        if self._config_text is None or self._config_text[0] != values:
            self._config_text = (values, json.dumps(asdict(self.config)))
        return self._config_text[1]

    def maybe_save(self) -> None:
        """Save the learner state every save_period wall seconds (when a path is set)."""
        if self.config.model_path and time.monotonic() - self._last_save >= self.config.save_period:
            self.save()

    def save(self) -> None:
        """Write the learner state to model_path; a failure is logged, never raised."""
        if not self.config.model_path:
            return
        self._last_save = time.monotonic()
        try:
            with self._lock:
                self.learner.save(self.config.model_path)
        except Exception as exc:  # noqa: BLE001 -- a failed save must not kill the learner
            self.learner.counts['save_failed'] += 1
            self.log.warn('save_failed', f'{self.config.model_path}: {exc}')

    def close(self) -> None:
        """Finish a running cycle, save, and stop the worker."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
        self.save()


def main(args=None) -> int:
    """Entry point: blimp_learner_node --ros-args --params-file config/learner.yaml."""
    return run(LearnerNode, args, prog='blimp_learner_node')


if __name__ == '__main__':
    raise SystemExit(main())
