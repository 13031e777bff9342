"""One commander, one state source, one learner, over real DDS (docs/security.md).

A second publisher appears on a loop topic: the node that listens holds its safe behaviour,
reports ERROR on /diagnostics naming the extra node, counts it, and resumes when the extra
publisher leaves. The graph is looked at every 0.05 s here (1 s by default).

State values carry their index (h = −0.9 + 0.01·i), so a transition's ends tell which two
states it joined; the intruder's states have h = 0.77.
"""
import argparse
from pathlib import Path

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from blimp_learning.bag import evaluate
from blimp_learning.bag.reader import open_bag
from blimp_learning.contract import COMMAND
from blimp_learning.ros import msgs
from blimp_learning.ros.controller_node import ControllerNode
from blimp_learning.ros.graph import build_graph
from blimp_learning.ros.learner_node import LearnerNode
from blimp_learning.ros.parameters import STATE_QOS
from blimp_learning.ros.sim_node import COMMAND_TOPIC, BlimpSimNode
from blimp_learning.sources import CUSTOM_DATA_KEY, SourceLog

CONFIG = Path(__file__).resolve().parents[1] / 'config'
DT = 0.25
CHECK = Parameter('source_check_period', value=0.05)
INTRUDER_H = 0.77


def h_of(i):
    return -0.9 + 0.01 * i


class Monitor:
    """Hears /diagnostics: the statuses of the one-source checks, by name."""

    def __init__(self, graph):
        self.node = graph.add(Node('monitor', context=graph.context))
        self.statuses = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_diag(self, msg):
        self.statuses += [st for st in msg.status if st.name.endswith('/sources')]

    def heard(self, name, level, text=''):
        return any(st.name == name and st.level == level and text in st.message for st in self.statuses)


def test_a_second_commander_holds_the_sim_on_the_safe_action_until_it_leaves(graph):
    sim = graph.add(BlimpSimNode(context=graph.context, start_timer=False, parameter_overrides=[
        CHECK, Parameter('safe_action', value=[-0.2]), Parameter('command_timeout', value=0.0)]))
    monitor = Monitor(graph)
    ctrl = graph.add(Node('controller', context=graph.context))
    cmd = ctrl.create_publisher(Float64MultiArray, COMMAND_TOPIC, STATE_QOS)
    assert graph.spin_until(lambda: cmd.get_subscription_count() > 0
                            and sim.sources.guard.counts['checks'] > 0)

    def command_and_step(a, count):
        n = sim.stats[count]
        cmd.publish(msgs.command_to_msg([a]))
        assert graph.spin_until(lambda: sim.stats[count] > n)
        sim.step_once()
        return sim.sim.last_action.tolist()

    assert command_and_step(0.6, 'commands_accepted') == [0.6]
    teleop = graph.add(Node('teleop', context=graph.context, namespace='/bench'))
    # Absolute: the relative name would resolve in /bench, beside the loop, not on it.
    intruder = teleop.create_publisher(Float64MultiArray, COMMAND, STATE_QOS)
    assert graph.spin_until(lambda: sim.sources.guard.holding)
    intruder.publish(msgs.command_to_msg([0.9]))
    sim.step_once()                                   # the held 0.6 was dropped at the trip
    assert sim.sim.last_action.tolist() == [-0.2]
    assert command_and_step(0.6, 'commands_ignored') == [-0.2]
    assert graph.spin_until(lambda: monitor.heard('blimp_sim/sources', DiagnosticStatus.ERROR,
                                                  'extra /bench/teleop; first /controller'))
    teleop.destroy_publisher(intruder)
    assert graph.spin_until(lambda: not sim.sources.guard.holding)
    assert graph.spin_until(lambda: monitor.heard('blimp_sim/sources', DiagnosticStatus.OK))
    assert command_and_step(0.4, 'commands_accepted') == [0.4]
    stats = sim.stats
    assert stats['commander_intrusions'] == 1 and stats['held_steps'] == 2
    assert stats['commands_ignored'] >= 1 and sim.sources.guard.counts['cleared'] == 1


def test_a_second_state_source_gives_the_safe_command_and_no_transitions_until_it_leaves(graph):
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        CHECK, Parameter('inline_cycle', value=True), Parameter('retrain_period', value=0.2),
        Parameter('n_candidates', value=50)]))
    ctrl = graph.add(ControllerNode(context=graph.context, parameter_overrides=[
        CHECK, Parameter('safe_command', value=0.05), Parameter('model_timeout', value=1e12)]))
    monitor = Monitor(graph)
    driver = graph.add(Node('driver', context=graph.context))
    state = driver.create_publisher(Odometry, '/blimp/state', STATE_QOS)
    commands = []
    driver.create_subscription(Float64MultiArray, '/blimp/motor_cmd',
                               lambda m: commands.append(m.data[0]), STATE_QOS)
    assert graph.spin_until(lambda: state.get_subscription_count() >= 2 and ctrl.model_seq is not None)

    def publish_state(i, pub=state, h=None):
        n_state, n_cmd = learner.received['state'], len(commands)
        pub.publish(msgs.state_to_msg(1000.0 + DT * i, [h_of(i) if h is None else h, 0.0]))
        assert graph.spin_until(lambda: learner.received['state'] > n_state and len(commands) > n_cmd)
        return commands[-1]

    before = [publish_state(i) for i in range(10)]
    # Transitions queued after the last look that saw one source are dropped with an intrusion:
    # let the learner look once more before the intruder comes.
    checks = learner.sources.guard.counts['checks']
    assert graph.spin_until(lambda: learner.sources.guard.counts['checks'] > checks + 1)
    replay = graph.add(Node('replay', context=graph.context))
    intruder = replay.create_publisher(Odometry, '/blimp/state', STATE_QOS)
    assert graph.spin_until(lambda: ctrl.sources.guard.holding and learner.sources.guard.holding)
    during = []
    for i in range(10, 18):
        during.append(publish_state(i))
        during.append(publish_state(i, intruder, INTRUDER_H))
    replay.destroy_publisher(intruder)
    assert graph.spin_until(lambda: not ctrl.sources.guard.holding and not learner.sources.guard.holding)
    after = [publish_state(i) for i in range(18, 28)]

    assert all(a != 0.05 for a in before + after) and during == [0.05] * 16
    assert ctrl.counts['fallback_state_sources'] == 16
    transitions = list(learner.learner.buffer) + list(learner.pending)
    starts = sorted(int(round((tr.s[0] + 0.9) / 0.01)) for tr in transitions)
    assert starts == list(range(9)) + list(range(18, 27))     # none from the intrusion
    assert all(not np.isclose(tr.s_next[0], INTRUDER_H) for tr in transitions)
    assert learner.pairer.rejected['sources'] >= 16
    for node, name in ((ctrl, 'blimp_learning/controller/sources'),
                       (learner, 'blimp_learning/learner/sources')):
        assert node.sources.guard.counts['intrusions'] == 1
        assert graph.spin_until(lambda name=name: monitor.heard(name, DiagnosticStatus.ERROR, 'extra /replay')
                                and monitor.heard(name, DiagnosticStatus.OK))


def _fast_check_configs(tmp_path):
    """config/*.yaml with every node looking at the graph every 0.05 s."""
    out = tmp_path / 'config'
    out.mkdir()
    for path in CONFIG.glob('*.yaml'):
        doc = yaml.safe_load(path.read_text())
        for section in doc.values():
            section['ros__parameters']['source_check_period'] = 0.05
        (out / path.name).write_text(yaml.safe_dump(doc))
    return out


def test_a_bag_recorded_with_a_second_commander_is_flagged_by_blimp_eval(graph, tmp_path, capsys):
    bag = tmp_path / 'bag'
    nodes = build_graph(graph.context, _fast_check_configs(tmp_path), bag, seed=1)
    for node in nodes:
        graph.add(node)
    sim, learner, ctrl, rec = nodes
    assert graph.spin_until(lambda: sim.sim.t >= 20.0, 60)
    assert sim.sources.guard.counts['checks'] > 0 and not sim.sources.guard.holding
    teleop = graph.add(Node('teleop', context=graph.context))
    intruder = teleop.create_publisher(Float64MultiArray, COMMAND_TOPIC, STATE_QOS)
    assert graph.spin_until(lambda: sim.sources.guard.holding and learner.sources.guard.holding, 10)
    t_trip = sim.sim.t
    assert graph.spin_until(lambda: sim.sim.t >= t_trip + 5.0, 30)   # the loop goes on, held
    teleop.destroy_publisher(intruder)
    assert graph.spin_until(lambda: not sim.sources.guard.holding, 10)
    t_resume = sim.sim.t
    assert graph.spin_until(lambda: sim.sim.t >= t_resume + 10.0, 30)
    rec.close_bag()
    assert sim.stats['held_steps'] >= 20 and sim.stats['commander_intrusions'] == 1
    assert learner.pairer.rejected['sources'] > 0
    assert not ctrl.sources.guard.counts['intrusions']     # the controller's inputs had one source

    parser = argparse.ArgumentParser()
    evaluate.add_arguments(parser)
    capsys.readouterr()
    assert evaluate.run(parser.parse_args([str(bag), '--no-plot', '--no-sim', '--out', str(tmp_path)])) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith('sources:'))
    assert 'MORE THAN ONE SOURCE' in line and '/blimp/motor_cmd: 2 at once' in line, line
    assert '/teleop' in line and 'blimp_sim/sources' in line and 'blimp_learning/learner/sources' in line
    log = SourceLog.from_json(open_bag(bag).metadata['custom_data'][CUSTOM_DATA_KEY])
    assert log.nodes[COMMAND] == ['/blimp_controller_node', '/teleop']
    assert log.nodes['/blimp/state'] == ['/blimp_sim_node'] and log.most['/blimp/state'] == 1
    (start, end), = log.multiple[COMMAND]      # sim time, as the bag's stamps
    assert 19.0 <= start <= end <= t_resume + 1.0     # the teleop came at 20 s and left before t_resume


def test_the_learner_drops_the_transitions_queued_since_its_last_look_with_one_source(graph):
    # The check runs by hand here (its timer is 1000 s away), so the window is exact.
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        Parameter('source_check_period', value=1000.0), Parameter('inline_cycle', value=True),
        Parameter('retrain_period', value=1000.0)]))
    driver = graph.add(Node('driver', context=graph.context))
    state = driver.create_publisher(Odometry, '/blimp/state', STATE_QOS)
    cmd = driver.create_publisher(Float64MultiArray, COMMAND_TOPIC, STATE_QOS)
    assert graph.spin_until(lambda: state.get_subscription_count() and cmd.get_subscription_count())

    def feed(indices):
        for i in indices:
            n = learner.received['state']
            cmd.publish(msgs.command_to_msg([0.1]))
            state.publish(msgs.state_to_msg(1000.0 + DT * i, [h_of(i), 0.0]))
            assert graph.spin_until(lambda n=n: learner.received['state'] > n)

    feed(range(6))
    learner.sources.check()                   # one source: transitions 0→1 … 4→5 are clean
    feed(range(6, 10))                        # 5→6 … 8→9 queued after that look
    replay = graph.add(Node('replay', context=graph.context))
    replay.create_publisher(Odometry, '/blimp/state', STATE_QOS)
    assert graph.spin_until(lambda: learner.count_publishers('/blimp/state') == 2)
    learner.sources.check()
    assert learner.sources.guard.holding
    starts = [int(round((tr.s[0] + 0.9) / 0.01)) for tr in learner.pending]
    assert starts == [0, 1, 2, 3, 4]
    assert learner.pairer.rejected['sources'] == 4
