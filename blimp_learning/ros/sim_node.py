"""blimp_sim_node: the simulated blimp standing in for the hardware driver (docs/architecture.md §3, §4).

Publishes ``/blimp/state`` (nav_msgs/Odometry) once per period and applies the latest
``/blimp/motor_cmd`` with a zero-order hold. Physics lives in blimp_sim.simulation/heave;
this file is rclpy glue only.

Time. The node steps on a *steady* (wall) timer, never on ROS time, so it can own ``/clock``:
with ``publish_clock`` it publishes the clock at t_k, then the state stamped t_k, and other
nodes run with ``use_sim_time``. ``real_time_factor`` paces it (sim seconds per wall second;
0 or inf: as fast as possible). Without ``publish_clock`` the stamps are the node's clock at
start plus k·dt.

Lockstep. With ``lockstep`` the step from s_k waits for the first valid command received after
s_k was published (or ``lockstep_timeout`` wall seconds; 0 waits forever) and is taken as soon
as it arrives, so a controller that answers each state makes the run reproducible for a seed.

In-process use (``ros.graph``): ``BlimpSimNode(context=ctx, parameter_overrides=[...])`` on the
executor of the other nodes; ``start_timer=False`` leaves the stepping to ``step_once()``.

Walls. A step that touched the floor or ceiling publishes ``blimp/contact`` (a Header stamped as
the state ending it) before that state, a rate-limited WARN and the physics status.

One commander. With more than one publisher on ``/blimp/motor_cmd`` (``source_watch``, every
``source_check_period`` wall seconds) the sim applies its safe action and reports ERROR on
/diagnostics (``blimp_sim/sources``) until one remains.
"""
import json
import math
import sys
import time
from typing import Dict, Optional

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64MultiArray, Header

from blimp_learning.contract import COMMAND, CONTACT, STATE, hardware_id, relative
from blimp_learning.params.sim import SimConfig
from blimp_learning.ros import msgs
from blimp_learning.ros.parameters import (
    STATE_QOS,
    ConfigError,
    declare_config,
    parameter_overrides_from_yaml,
    run,
)
from blimp_learning.ros.source_watch import SourceWatch
from blimp_sim.simulation import CommandHold, NonFiniteState, Simulation

__all__ = ['COMMAND_TOPIC', 'STATE_TOPIC', 'BlimpSimNode', 'SimConfigError', 'main',
           'parameter_overrides_from_yaml']

# Relative: they resolve in the node's namespace (-r __ns:=/blimp2 moves them); /clock is global.
STATE_TOPIC, COMMAND_TOPIC, CONTACT_TOPIC = relative(STATE), relative(COMMAND), relative(CONTACT)
#: BlimpHeave parameters the node exposes (the box is the learner's business, not the sim's).
PHYSICS = SimConfig.physics_names()
PHYSICS_STATUS_EVERY = 40   # steps between physics statuses on /diagnostics (and the first, and contacts)
PHYSICS_STATUS = 'blimp_sim/physics'
#: The name the sim's start-up errors had before it declared its parameters like the other nodes.
SimConfigError = ConfigError


class BlimpSimNode(Node):
    """The sim node; see the module docstring for time, lockstep and in-process use."""

    def __init__(self, node_name: str = 'blimp_sim_node', *, start_timer: bool = True, **kwargs):
        super().__init__(node_name, **kwargs)
        self.config = declare_config(self, SimConfig, on_change=self._on_change)
        c = self.config
        start_ns = (int(round(c.start_time * 1e9)) if c.publish_clock
                    else self.get_clock().now().nanoseconds)
        seed = None if c.seed < 0 else c.seed
        self.sim = Simulation(c.model(), list(c.initial_state), seed,
                              CommandHold(list(c.safe_action), c.command_timeout), start_ns)
        self.lockstep_timeouts = 0
        self.held_steps = 0            # steps taken with the safe action: more than one commander
        self.commands_ignored = 0      # good commands not applied for that reason
        self.failed = False                     # the state went non-finite: no more steps
        self.failure = ''                       # ...and why
        self._last_warn: Dict[str, float] = {}
        self.warned: Dict[str, int] = {}        # warnings written per kind (rate-limited)
        self._published_first = False
        self._command_since_publish = False
        self._published_wall = time.monotonic()
        self._next_due = time.monotonic()

        self.state_pub = self.create_publisher(Odometry, STATE_TOPIC, STATE_QOS)
        self.contact_pub = self.create_publisher(Header, CONTACT_TOPIC, STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._physics_sent = False
        self.clock_pub = (self.create_publisher(ClockMsg, '/clock', QoSProfile(depth=10))
                          if c.publish_clock else None)
        self._clock_msg = ClockMsg()
        self._state_msg = None   # the state message reused per step (msgs.StateMessage)
        command_sub = self.create_subscription(Float64MultiArray, COMMAND_TOPIC, self._on_command,
                                               STATE_QOS)
        # One commander (docs/driver_contract.md): with more, hold the safe action.
        self.sources = (SourceWatch(self, [command_sub], 'blimp_sim/sources', c.source_check_period,
                                    on_check=self._on_sources, diag_pub=self.diag_pub)
                        if c.source_check_period > 0 else None)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = None
        if start_timer:
            self._make_timer()
        self.get_logger().info(
            f'preset {c.preset}, dt {self.sim.model.dt} s, real_time_factor {c.real_time_factor}, '
            f'lockstep {c.lockstep}, publish_clock {c.publish_clock}')

    # --- parameters ---------------------------------------------------------------------------

    def _on_change(self, config: SimConfig, changed: frozenset) -> None:
        """Apply a validated run-time change (the read-only parameters ROS refused already)."""
        if changed & set(PHYSICS):
            self.sim.replace_model(config.model(), keep_lift='L0' not in changed)
            self._physics_sent = False
        self.sim.hold.safe_action = np.asarray(config.safe_action, dtype=float)
        self.sim.hold.timeout = config.command_timeout
        self.config = config
        if self.timer is not None and changed & {'dt', 'real_time_factor', 'lockstep', 'lockstep_timeout'}:
            self.destroy_timer(self.timer)
            self._make_timer()

    # --- pacing ---------------------------------------------------------------------------------

    def _period(self) -> float:
        """Wall seconds per step, 0 for as fast as possible."""
        return self.config.step_period()

    def _make_timer(self) -> None:
        period = self._period()
        if period == 0 and self.config.lockstep:
            # Steps happen on command arrival; the timer only watches the timeout.
            timeout = self.config.lockstep_timeout
            period = min(timeout / 4, 0.05) if timeout > 0 else 0.05
        self.timer = self.create_timer(max(period, 1e-6), self._on_timer, clock=self._steady)

    def _on_timer(self) -> None:
        if not self._published_first:
            if self._ready_to_start():
                self._publish()
                self._next_due = time.monotonic() + self._period()
            return
        self._maybe_step(time.monotonic())

    def _ready_to_start(self) -> bool:
        n = self.config.wait_for_subscribers
        if n == 0:
            return True
        cmd_ok = not self.config.lockstep or self.count_publishers(COMMAND_TOPIC) > 0
        return self.state_pub.get_subscription_count() >= n and cmd_ok

    def _maybe_step(self, now: float) -> None:
        if not self._published_first or self.failed or now < self._next_due:
            return
        if self.config.lockstep and not self._command_since_publish:
            timeout = self.config.lockstep_timeout
            if timeout == 0 or now - self._published_wall < timeout:
                return
            self.lockstep_timeouts += 1
            self._warn('lockstep', f'no command within {timeout} s of the state at t={self.sim.t:.3f}; '
                       'stepping with the held or safe action')
        self.step_once()
        period = self._period()
        # No catch-up burst after a stall: a late step moves the schedule.
        self._next_due = max(self._next_due + period, now) if period > 0 else now

    # --- stepping and publishing ------------------------------------------------------------

    def step_once(self, action=None) -> np.ndarray:
        """Advance one period (``action`` or the held command), publish clock and state; return s.

        A step whose state goes non-finite is not taken: the error is logged and sent on
        /diagnostics, ``failed`` is set (the entry point exits 1) and the last state is held.
        """
        if not self._published_first:
            self._publish()
        if self.failed:
            return self.sim.observed.copy()
        stale_before = self.sim.stale_steps
        if action is None and self._holding():
            action = self.sim.hold.safe_action
            self.held_steps += 1
        try:
            self.sim.step(action)
        except NonFiniteState as exc:
            self._fail(f'{exc}: the physics parameters ({", ".join(PHYSICS)}) make the integration '
                       'diverge; stopped')
            return self.sim.observed.copy()
        if self.sim.stale_steps > stale_before and self.sim.hold.action_ is not None:
            self._warn('stale', f"command older than {self.config.command_timeout} s; "
                       f'applying the safe action {self.sim.hold.safe_action.tolist()}')
        self._publish()
        return self.sim.observed.copy()

    def _publish(self) -> None:
        stamp = Time(sec=self.sim.t_ns // 1_000_000_000, nanosec=self.sim.t_ns % 1_000_000_000)
        if self.clock_pub is not None:
            self._clock_msg.clock = stamp
            self.clock_pub.publish(self._clock_msg)
        sigma = self.sim.model.sensor_noise_std
        variances = (sigma[0] ** 2, sigma[1] ** 2)
        if self._state_msg is None or self._state_msg.variances != variances:   # a new model's noise
            self._state_msg = msgs.StateMessage(*variances)
        msg = self._state_msg(stamp, self.sim.observed)   # exact integer ns; a float of seconds would round
        if self.sim.last_step_touched:   # before the state it ends (docs/driver_contract.md §2a)
            self.contact_pub.publish(Header(stamp=stamp, frame_id=self.sim.last_contact_wall))
            self._warn('wall_contact', f'the blimp touched the {self.sim.last_contact_wall} at '
                       f'h = {self.sim.state[0]:.3f} m (contact {self.sim.contacts})')
        self.state_pub.publish(msg)
        if not self._physics_sent or self.sim.k % PHYSICS_STATUS_EVERY == 0 or self.sim.last_step_touched:
            self._publish_physics('WARN' if self.sim.last_step_touched else 'OK',
                                  'wall contact' if self.sim.last_step_touched else 'simulating')
        self._published_first = True
        self._command_since_publish = False
        self._published_wall = time.monotonic()

    def _publish_physics(self, level: str, message: str) -> None:
        """The settings of this run on /diagnostics, so a bag says what it was recorded with."""
        config = {'preset': self.config.preset, **self.sim.model.params}
        values = [KeyValue(key='config', value=json.dumps(config)),
                  KeyValue(key='t', value=f'{self.sim.t:.3f}'),
                  *(KeyValue(key=k, value=str(v)) for k, v in self.stats.items())]
        array = DiagnosticArray(status=[DiagnosticStatus(
            level=getattr(DiagnosticStatus, level), name=PHYSICS_STATUS, message=message,
            hardware_id=hardware_id(self.get_namespace()), values=values)])
        array.header.stamp = Time(sec=self.sim.t_ns // 1_000_000_000, nanosec=self.sim.t_ns % 1_000_000_000)
        self.diag_pub.publish(array)
        self._physics_sent = True

    def _fail(self, text: str) -> None:
        self.failed, self.failure = True, text
        self.get_logger().error(text)
        self._publish_physics('ERROR', text)

    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            a = msgs.command_from_msg(msg, n_actions=1)
        except ValueError as exc:
            self.sim.hold.reject()
            self._warn('rejected', f'{exc} (rejected so far: {self.sim.hold.rejected}); '
                       'keeping the held command')
            return
        if self._holding():
            self.commands_ignored += 1
        else:
            self.sim.hold.accept(a, self.sim.t)
        if self.config.lockstep and self._published_first:
            self._command_since_publish = True
            self._maybe_step(time.monotonic())

    def _holding(self) -> bool:
        return self.sources is not None and self.sources.guard.holding

    def _on_sources(self, guard, changes) -> None:
        # A command that arrived before the look at the graph may be the intruder's: drop it.
        if changes and guard.holding:
            self.sim.hold.clear()

    def _warn(self, kind: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warn.get(kind, -math.inf) >= self.config.warn_period:
            self._last_warn[kind] = now
            self.warned[kind] = self.warned.get(kind, 0) + 1
            self.get_logger().warning(text)

    # --- introspection --------------------------------------------------------------------

    @property
    def stats(self) -> Dict[str, int]:
        """Counters: steps, commands, stale and held steps (more than one commander), contacts."""
        return {'steps': self.sim.k, 'commands_accepted': self.sim.hold.accepted,
                'commands_rejected': self.sim.hold.rejected, 'stale_steps': self.sim.stale_steps,
                'lockstep_timeouts': self.lockstep_timeouts, 'held_steps': self.held_steps,
                'commands_ignored': self.commands_ignored,
                'commander_intrusions': self.sources.guard.counts['intrusions'] if self.sources else 0,
                'wall_contacts': self.sim.contacts,
                'last_contact': '' if self.sim.contacts == 0 else f'{self.sim.last_contact_time:.3f}'}


def main(args: Optional[list] = None) -> int:
    """Entry point: ``blimp_sim_node --ros-args --params-file config/sim.yaml``."""
    return run(BlimpSimNode, args, prog='blimp_sim_node')


if __name__ == '__main__':
    sys.exit(main())
