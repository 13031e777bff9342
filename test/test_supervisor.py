"""The controller's supervision: pairing, ageing, fallback; the node and the numpy loop agree."""
import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from blimp_learning.control.config import ControllerConfig
from blimp_learning.control.lqr import LQRTracker
from blimp_learning.control.mpc_params import SIM_TIME_LIMIT
from blimp_learning.control.supervisor import STORE_SIZE, Supervisor
from blimp_learning.evaluation.loop import ClosedLoop
from blimp_learning.online.config import LearnerConfig
from blimp_learning.ros import msgs
from blimp_learning.ros.controller_node import ControllerNode
from blimp_learning.ros.learner_node import LearnerNodeConfig
from blimp_learning.ros.parameters import LATCHED_QOS, STATE_QOS
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

DT = 0.25
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[0.0], [0.04]])
Q, R, TOL = np.diag([10.0, 1.0]), np.eye(1), [0.05, 0.05]
S_STAR, A_STAR = np.array([0.5, 0.0]), np.array([0.0])


def supervisor(**kw):
    settings = dict(x_lo=[-1, -0.6, -1], x_hi=[1, 0.6, 1], safe_command=0.2, model_timeout=2.0)
    return Supervisor(LQRTracker(Q, R, TOL), **{**settings, **kw})


def publish(sup, t, seq, s_star=S_STAR):
    sup.on_target(t, seq, s_star, A_STAR)
    sup.on_jacobians(t, seq, A, B, A @ s_star)


def test_pairs_one_publication_keeps_the_law_until_it_is_stale():
    sup = supervisor()
    assert sup.command(0.0, [0.0, 0.0])[0] == 0.2 and sup.fallback == 'no_model'
    publish(sup, 1.0, 3)
    assert sup.model_seq == 3
    assert sup.command(2.5, [0.0, 0.0])[0] > 0 and sup.fallback == ''    # below s*: push up
    assert sup.command(3.5, [0.0, 0.0])[0] == 0.2 and sup.fallback == 'stale_model'
    assert sup.counts['fallback_stale_model'] == 1


def test_a_clock_reset_ages_the_model_from_the_new_time():
    sup = supervisor()
    publish(sup, 100.0, 1)
    assert sup.command(0.0, [0.0, 0.0])[0] != 0.2          # the clock went back: fresh from t=0
    assert sup.model_stamp == 0.0
    assert sup.command(2.5, [0.0, 0.0])[0] == 0.2          # ... and stale 2 s later
    assert sup.fallback == 'stale_model'


def test_a_restarted_learners_reused_seq_does_not_pair_across_stamps():
    sup = supervisor()
    sup.on_jacobians(1.0, 5, A, B, A @ S_STAR)
    sup.on_target(2.0, 5, S_STAR, A_STAR)
    assert sup.model_seq is None
    sup.on_jacobians(2.0, 5, A, B, A @ S_STAR)
    assert sup.model_seq == 5 and sup.model_stamp == 2.0


def test_unpaired_messages_are_dropped_counted_and_warned_once_each():
    warnings = []
    sup = supervisor(warn=lambda kind, text: warnings.append(kind))
    for seq in range(STORE_SIZE + 3):
        sup.on_target(0.0, seq, S_STAR, A_STAR)
    assert sup.counts['unpaired_target'] == 3 and warnings.count('unpaired_target') == 3
    assert sup.model_seq is None


def test_rejections_are_counted_and_fall_back_with_their_reason():
    sup = supervisor()
    sup.on_target(0.0, 1, np.array([5.0, 0.0]), A_STAR)       # outside the box
    assert sup.counts['rejected_target'] == 1
    sup.on_target(0.0, 2, S_STAR, A_STAR)
    sup.on_jacobians(0.0, 2, A, np.zeros((2, 1)), A @ S_STAR)   # uncontrollable
    assert sup.counts['rejected_model'] == 1
    assert sup.command(0.0, [0.0, 0.0])[0] == 0.2 and sup.fallback == 'rejected_model'
    publish(sup, 0.0, 3)
    assert sup.command(0.0, [0.0, 0.0], problem='state_sources')[0] == 0.2
    assert sup.fallback == 'state_sources'
    sup.forget()
    assert sup.command(0.0, [0.0, 0.0])[0] == 0.2 and sup.fallback == 'no_model'


def test_the_loop_pairs_states_with_the_learner_nodes_dt_tolerance():
    loop = ClosedLoop(Simulation(BlimpHeave.realistic(), [0.0, 0.0], 0, CommandHold([0.0], 1.0)),
                      LearnerConfig())
    assert loop.pairer.dt_tolerance == LearnerNodeConfig().dt_tolerance


class Peer:
    """Publishes /clock, state and the learner's messages into the controller; hears commands."""

    def __init__(self, graph):
        self.node = graph.add(Node('peer', context=graph.context))
        self.clock = self.node.create_publisher(Clock, '/clock', 10)
        self.state = self.node.create_publisher(Odometry, '/blimp/state', STATE_QOS)
        self.target = self.node.create_publisher(Float64MultiArray, '/blimp/learner/target', LATCHED_QOS)
        self.jac = self.node.create_publisher(Float64MultiArray, '/blimp/learner/jacobians', LATCHED_QOS)
        self.commands = []
        self.node.create_subscription(Float64MultiArray, '/blimp/motor_cmd',
                                      lambda m: self.commands.append(m.data[0]), STATE_QOS)


def feed(graph, ctrl, peer, t, s, pub):
    """At clock time t: the learner's publication (if any), then the state and its command."""
    stamp = msgs.sec_to_stamp(t)
    peer.clock.publish(Clock(clock=stamp))
    ns = stamp.sec * 1_000_000_000 + stamp.nanosec
    assert graph.spin_until(lambda: ctrl.get_clock().now().nanoseconds == ns, 10)
    if pub is not None:
        n = ctrl.counts['received_jacobians']
        peer.target.publish(msgs.target_to_msg(t, pub.model_seq, pub.s_star, pub.a_star))
        peer.jac.publish(msgs.jacobians_to_msg(t, pub.model_seq, DT, pub.A, pub.B, pub.f, pub.f_ends,
                                               pub.braking))
        assert graph.spin_until(lambda: ctrl.counts['received_jacobians'] == n + 1
                                and ctrl.counts['received_target'] == n + 1, 10)
    n = len(peer.commands)
    peer.state.publish(msgs.state_to_msg(t, s))
    assert graph.spin_until(lambda: len(peer.commands) > n, 10)


def test_the_controller_node_and_the_numpy_loop_give_the_same_commands(graph):
    # A numpy run with publications that go stale before the next cycle (timeout 1.9 s, cycle 2.5 s);
    # its learner's publications and states, replayed into the node, must give its commands.
    timeout, duration = 1.9, 40.0
    loop = ClosedLoop(Simulation(BlimpHeave.realistic(), [0.0, 0.0], 2, CommandHold([0.0], 1.0)),
                      LearnerConfig(seed=2, noise_floor=0.01, n_candidates=300),
                      ControllerConfig(model_timeout=timeout))
    states = []
    while loop.sim.t < duration:
        states.append((loop.sim.t, loop.sim.observed[:2].copy()))
        loop.step()
    published = dict(loop.record.publications)
    assert len(published) >= 5
    fallbacks = {k for k, v in loop.supervisor.counts.items() if k.startswith('fallback_') and v}
    assert {'fallback_no_model', 'fallback_stale_model'} <= fallbacks

    ctrl = graph.add(ControllerNode(context=graph.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('model_timeout', value=timeout),
        Parameter('source_check_period', value=0.0), Parameter('mpc.time_limit', value=SIM_TIME_LIMIT)]))
    peer = Peer(graph)
    assert graph.spin_until(lambda: peer.state.get_subscription_count() > 0
                            and peer.jac.get_subscription_count() > 0
                            and peer.clock.get_subscription_count() > 0, 10)
    for t, s in states:
        feed(graph, ctrl, peer, t, s, published.get(t))
    assert len(peer.commands) == len(loop.record.commands)
    np.testing.assert_allclose(peer.commands, loop.record.commands, rtol=0, atol=1e-12)
    for key in ('targets_reached', 'fallback_no_model', 'fallback_stale_model'):
        assert ctrl.counts[key] == loop.supervisor.counts[key], key

