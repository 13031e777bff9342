"""Seeded fuzz: a thousand malformed messages at the controller, the learner and the sim, over DDS.

The recorder listens to the learner's and the sim's share: it records bytes without judging them,
so it must simply keep every message.

Every malformed message must be rejected and counted (in /diagnostics for the controller and
the learner, in ``stats`` for the sim), each kind logged once (the warn period is longer than
the test), no exception may escape a callback (``spin_once`` re-raises one), and every command
the controller publishes stays finite and in [-1, 1]. Each message is published in lockstep
(the next one only after the node took the last), so the expected counts are exact.

The controller runs on its own domain: the learner publishes targets of its own, which would
otherwise reach it.
"""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from blimp_learning.ros import msgs
from blimp_learning.ros.controller_node import ControllerNode
from blimp_learning.ros.learner_node import LearnerNode
from blimp_learning.ros.parameters import LATCHED_QOS, STATE_QOS
from blimp_learning.ros.sim_node import BlimpSimNode

SEED = 20261213
N_CONTROLLER = 1200        # states, targets and Jacobians at the controller (each sub-kind ~20 times)
N_LEARNER_SIM = 1200       # states and commands at the learner; the commands also at the sim
DT = 0.25
A_OK = np.array([[1.0, DT], [0.0, 1.0]])
B_OK = np.array([[0.0], [0.04]])
LO, HI = np.array([-1.0, -0.6, -1.0]), np.array([1.0, 0.6, 1.0])
BAD_VALUES = (math.nan, math.inf, -math.inf)


@pytest.fixture
def second_graph():
    """A Graph on a second private domain."""
    import rclpy
    from conftest import Graph
    from domain_coordinator import domain_id
    from rclpy.context import Context
    with domain_id() as did:
        context = Context()
        rclpy.init(context=context, domain_id=int(did))
        g = Graph(context)
        yield g
        g.close()
        context.try_shutdown()


class Fuzzer:
    """Publishes on the contract topics and keeps what it hears on /blimp/motor_cmd and /diagnostics."""

    def __init__(self, graph):
        self.node = graph.add(Node('fuzzer', context=graph.context))
        self.state = self.node.create_publisher(Odometry, '/blimp/state', STATE_QOS)
        self.cmd = self.node.create_publisher(Float64MultiArray, '/blimp/motor_cmd', STATE_QOS)
        self.target = self.node.create_publisher(Float64MultiArray, '/blimp/learner/target', LATCHED_QOS)
        self.jac = self.node.create_publisher(Float64MultiArray, '/blimp/learner/jacobians', LATCHED_QOS)
        self.commands, self.diagnostics = [], {}
        self.node.create_subscription(Float64MultiArray, '/blimp/motor_cmd',
                                      lambda m: self.commands.append(list(m.data)), STATE_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_diag(self, msg):
        for st in msg.status:
            self.diagnostics[st.name] = {kv.key: kv.value for kv in st.values}


def state(rng, k, bad=None):
    s = rng.uniform(LO[:2], HI[:2])
    if bad == 'non_finite':
        s[rng.integers(2)] = rng.choice(BAD_VALUES)
    elif bad == 'huge':
        s = rng.choice([-1.0, 1.0], 2) * 10.0 ** rng.uniform(5, 308, 2)
    return msgs.state_to_msg(DT * k, s)


def corrupted(rng, data, kind, pad, max_extra):
    """The corruptions targets and Jacobians share: one non-finite value, or a wrong size."""
    if kind == 'non_finite':
        data[rng.integers(len(data))] = rng.choice(BAD_VALUES)
    elif kind == 'size':
        if rng.random() < 0.5:
            data = data[:rng.integers(0, len(data))]
        else:
            data = data + [pad] * int(rng.integers(1, max_extra + 1))
    return data


def target(rng, seq, kind=None):
    x = rng.uniform(LO, HI)
    if kind == 'outside':
        x[rng.integers(3)] = rng.choice([-1.0, 1.0]) * rng.uniform(1.5, 1e6)
    msg = msgs.target_to_msg(1.0, seq, x[:2], x[2:])
    data = corrupted(rng, list(msg.data), kind, pad=0.0, max_extra=4)
    if kind == 'offset':
        msg.layout.data_offset = int(rng.choice([0, 1, 2, 4, 7, 1000]))
    elif kind == 'dims':
        msg.layout.dim = [MultiArrayDimension(label='x', size=int(rng.integers(0, 9)), stride=1)
                          for _ in range(int(rng.integers(1, 3)))]
        if len(msg.layout.dim) == 1 and msg.layout.dim[0].size == 3:
            msg.layout.dim[0].size = 4
    elif kind == 'stamp':
        data[rng.integers(3)] = rng.choice([-1.0, 0.5, -7.25])
    msg.data = data
    return msg


def jacobians(rng, seq, kind=None):
    A, B = A_OK + rng.normal(0, 0.05, (2, 2)), B_OK + rng.normal(0, 0.005, (2, 1))
    if kind == 'uncontrollable':
        A, B = (A, np.zeros((2, 1))) if rng.random() < 0.5 else (np.eye(2), np.array([[1.0], [0.0]]))
    msg = msgs.jacobians_to_msg(1.0, seq, DT, A, B, rng.uniform(-1, 1, 2))
    data = corrupted(rng, list(msg.data), kind, pad=1.0, max_extra=8)
    if kind == 'dims':
        dims = msg.layout.dim
        choice = rng.integers(5)
        if choice == 0:
            dims[0].label, dims[1].label = 'cols', 'rows'
        elif choice == 1:
            dims[rng.integers(2)].size += int(rng.integers(1, 3))
        elif choice == 2:
            dims[rng.integers(2)].stride += 1
        elif choice == 3:
            msg.layout.dim = [dims[0]]
        else:
            msg.layout.dim = [*dims, MultiArrayDimension(label='extra', size=1, stride=1)]
    elif kind == 'offset':
        msg.layout.data_offset = int(rng.choice([0, 3, 5, 100]))
    elif kind == 'dt':
        data[3] = -abs(rng.normal()) if rng.random() < 0.5 else 0.0
    elif kind == 'stamp':
        data[rng.integers(3)] = rng.choice([-1.0, 0.5, -3.0])
    msg.data = data
    return msg


def bad_command(rng):
    kind = rng.choice(['non_finite', 'size', 'offset', 'dims'])
    msg = msgs.command_to_msg([rng.uniform(-1, 1)])
    if kind == 'non_finite':
        msg.data = [float(rng.choice(BAD_VALUES))]
    elif kind == 'size':
        n = int(rng.choice([0, 2, 3, 7]))
        msg.data = list(rng.uniform(-1, 1, n))
        msg.layout.dim = [] if rng.random() < 0.5 else [MultiArrayDimension(label='motor', size=n, stride=n)]
    elif kind == 'offset':
        msg.layout.data_offset = int(rng.integers(1, 5))
    else:
        msg.layout.dim = [MultiArrayDimension(label='motor', size=int(rng.choice([0, 2, 5])), stride=1)] \
            if rng.random() < 0.5 else [MultiArrayDimension(label='motor', size=1, stride=1)] * 2
    return msg


def published(graph, pub, msg, counter, timeout=5.0):
    """Publish and spin until ``counter()`` moves: the node has taken the message."""
    n = counter()
    pub.publish(msg)
    assert graph.spin_until(lambda: counter() > n, timeout), 'message not delivered'


def assert_command_ok(commands):
    a = np.array(commands, dtype=float)
    assert a.shape[1:] == (1,)
    assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)


def test_fuzz_controller(graph, capfd):
    ctrl = graph.add(ControllerNode(context=graph.context, parameter_overrides=[
        Parameter('warn_period', value=1e6), Parameter('model_timeout', value=1e12),
        Parameter('diagnostics_period', value=0.2), Parameter('state_timeout', value=1e6)]))
    fz = Fuzzer(graph)
    assert graph.spin_until(lambda: fz.state.get_subscription_count() and fz.jac.get_subscription_count()
                            and fz.target.get_subscription_count(), 10)
    rng = np.random.default_rng(SEED)
    sent, expect = {}, {}
    got = ctrl.counts.__getitem__
    states_ok = 0
    seq = 0

    def count(name, key):
        sent[name] = sent.get(name, 0) + 1
        if key:
            expect[key] = expect.get(key, 0) + 1

    kinds = ['state', 'state', 'state_bad', 'state_huge', 'target_bad', 'jac_bad', 'jac_orphan',
             'uncontrollable', 'model_ok']
    n_msgs = 0
    while n_msgs < N_CONTROLLER:
        kind = kinds[rng.integers(len(kinds))]
        seq += 1
        if kind.startswith('state'):
            bad = {'state': None, 'state_bad': 'non_finite', 'state_huge': 'huge'}[kind]
            n_cmd = len(fz.commands)
            published(graph, fz.state, state(rng, seq, bad), lambda: got('received_state'))
            count(f'state {bad or "ok"}', 'rejected_state' if bad == 'non_finite' else None)
            if bad != 'non_finite':
                states_ok += 1
                assert graph.spin_until(lambda n=n_cmd: len(fz.commands) > n, 5)
            n_msgs += 1
        elif kind == 'target_bad':
            sub = str(rng.choice(['non_finite', 'size', 'offset', 'dims', 'outside', 'stamp']))
            published(graph, fz.target, target(rng, seq, sub), lambda: got('received_target'))
            count(f'target {sub}', 'rejected_target')
            n_msgs += 1
        elif kind == 'jac_bad':
            sub = str(rng.choice(['non_finite', 'size', 'dims', 'offset', 'dt', 'stamp']))
            published(graph, fz.jac, jacobians(rng, seq, sub), lambda: got('received_jacobians'))
            count(f'jacobians {sub}', 'rejected_jacobians')
            n_msgs += 1
        elif kind == 'jac_orphan':       # a valid message whose model_seq matches no target
            published(graph, fz.jac, jacobians(rng, 10**9 + seq), lambda: got('received_jacobians'))
            count('jacobians unmatched model_seq', None)
            n_msgs += 1
        else:                            # a valid target, then Jacobians that are or are not usable
            published(graph, fz.target, target(rng, seq), lambda: got('received_target'))
            jac_kind = 'uncontrollable' if kind == 'uncontrollable' else None
            published(graph, fz.jac, jacobians(rng, seq, jac_kind), lambda: got('received_jacobians'))
            count('target ok (paired)', None)
            count('jacobians uncontrollable' if jac_kind else 'jacobians ok',
                  'rejected_model' if jac_kind else None)
            assert ctrl.model_seq == (None if jac_kind else seq)
            n_msgs += 2
    orphans = sent['jacobians unmatched model_seq']
    for key, n in expect.items():
        assert ctrl.counts[key] == n, key
    assert orphans - 8 <= ctrl.counts['unpaired_jacobians'] <= orphans
    assert ctrl.counts['unpaired_targets'] == 0
    assert ctrl.counts['commands'] == states_ok == len(fz.commands)
    assert_command_ok(fz.commands)
    assert sum(c[0] != 0.0 for c in fz.commands) > 100       # LQR commands, not only the safe one
    # Logged once per kind, and the counts reached /diagnostics.
    for kind in ('state', 'target', 'jacobians', 'model', 'unpaired_jacobians'):
        assert ctrl.log.logged[kind] == 1, kind
    # Wait for a status that carries every final count: one that matches 'commands' alone may predate
    # the last messages (a model pair after the last state), on a loaded machine.
    keys = ('commands', 'rejected_state', 'rejected_target', 'rejected_jacobians', 'rejected_model',
            'unpaired_jacobians')

    def reported():
        diag = fz.diagnostics.get('blimp_learning/controller', {})
        return {key: diag.get(key) for key in keys}

    final = {key: str(ctrl.counts[key]) for key in keys}
    assert graph.spin_until(lambda: reported() == final, 30), (reported(), final)
    err = capfd.readouterr().err
    assert err.count(']: jacobians: ') == 1 and err.count(']: target: ') == 1
    # Still tracking after all that.
    published(graph, fz.target, msgs.target_to_msg(1.0, 7, [0.5, 0.0], [0.1]), lambda: got('received_target'))
    published(graph, fz.jac, msgs.jacobians_to_msg(1.0, 7, DT, A_OK, B_OK, A_OK @ [0.5, 0] + B_OK @ [0.1]),
              lambda: got('received_jacobians'))
    published(graph, fz.state, msgs.state_to_msg(0.0, [-0.5, 0.0]), lambda: got('received_state'))
    assert ctrl.model_seq == 7 and ctrl.fallback == ''
    total = sum(sent.values())
    rejected = {k: ctrl.counts[k] for k in ('rejected_state', 'rejected_target', 'rejected_jacobians',
                                            'rejected_model', 'unpaired_jacobians')}
    print(f'\ncontroller fuzz: {total} messages {dict(sorted(sent.items()))}; rejected {rejected}; '
          f'{len(fz.commands)} commands in [{min(fz.commands)[0]:.3f}, {max(fz.commands)[0]:.3f}]')


def test_fuzz_learner_and_sim(second_graph, capfd, tmp_path):
    from blimp_learning.bag.reader import open_bag
    from blimp_learning.ros.recorder_node import RecorderNode
    graph = second_graph
    # The fuzzer's states reach the learner beside the sim's publisher: its one-source check is off.
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        Parameter('warn_period', value=1e6), Parameter('inline_cycle', value=True),
        Parameter('retrain_period', value=0.3), Parameter('n_candidates', value=100),
        Parameter('source_check_period', value=0.0)]))
    sim = graph.add(BlimpSimNode(context=graph.context, start_timer=False, parameter_overrides=[
        Parameter('warn_period', value=1e6)]))
    rec = graph.add(RecorderNode(context=graph.context, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path / 'bag')),
        Parameter('topics', value=['/blimp/state', '/blimp/motor_cmd'])]))
    fz = Fuzzer(graph)
    assert graph.spin_until(lambda: fz.state.get_subscription_count() >= 2
                            and fz.cmd.get_subscription_count() >= 4, 10)   # learner, sim, recorder, fuzzer
    rng = np.random.default_rng(SEED + 1)
    sent = {}
    n_bad_state = n_bad_cmd = 0

    def seen_by_sim():
        return sim.stats['commands_accepted'] + sim.stats['commands_rejected']
    for k in range(N_LEARNER_SIM):
        r = rng.random()
        if r < 0.45:
            bad = None if r < 0.15 else ('non_finite' if r < 0.35 else 'huge')
            published(graph, fz.state, state(rng, k, bad),
                      lambda: min(learner.received['state'], rec.received['/blimp/state']))
            n_bad_state += bad == 'non_finite'
            key = f'state {bad or "ok"}'
        elif r < 0.55:
            n = seen_by_sim()
            published(graph, fz.cmd, msgs.command_to_msg([rng.uniform(-3, 3)]),
                      lambda: min(learner.received['command'], rec.received['/blimp/motor_cmd']))
            assert graph.spin_until(lambda n=n: seen_by_sim() > n, 5)
            key = 'command ok'
        else:
            n = seen_by_sim()
            published(graph, fz.cmd, bad_command(rng),
                      lambda: min(learner.received['command'], rec.received['/blimp/motor_cmd']))
            assert graph.spin_until(lambda n=n: seen_by_sim() > n, 5)
            n_bad_cmd += 1
            key = 'command malformed'
        sent[key] = sent.get(key, 0) + 1
    assert learner.pairer.rejected['non_finite'] == n_bad_state
    assert learner.pairer.rejected['bad_command'] == n_bad_cmd
    assert sim.stats['commands_rejected'] == n_bad_cmd
    assert sim.stats['commands_accepted'] == sent['command ok']
    assert learner.log.logged['bad_state'] == 1 and learner.log.logged['bad_command'] == 1
    assert sim.warned == {'rejected': 1}
    assert learner.cycles >= 1 and learner.learner.counts.get('cycle_failed', 0) == 0
    # A status with both final counts (one with the last bad command's may predate the last bad state).
    final = {'rejected_bad_command': str(n_bad_cmd), 'rejected_non_finite': str(n_bad_state)}

    def reported():
        diag = fz.diagnostics.get('blimp_learning/learner', {})
        return {key: diag.get(key) for key in final}
    assert graph.spin_until(lambda: reported() == final, 30), (reported(), final)
    # The sim still steps with the last accepted command (saturated to [-1, 1]).
    s = sim.step_once()
    assert np.all(np.isfinite(s)) and abs(sim.sim.last_action[0]) <= 1.0
    assert capfd.readouterr().err.count('bad_command: ') == 1
    # The recorder took every message as it came (it records bytes, it does not judge them).
    rec.close_bag()
    assert not rec.failed and len(open_bag(tmp_path / 'bag')) == N_LEARNER_SIM
    print(f'\nlearner/sim fuzz: {sum(sent.values())} messages {dict(sorted(sent.items()))}; learner rejected '
          f'{dict(learner.pairer.rejected)}; sim rejected {sim.stats["commands_rejected"]} commands')
