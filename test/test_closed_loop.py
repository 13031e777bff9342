"""The whole loop in one process over real DDS: sim (lockstep, /clock), learner, controller."""
from pathlib import Path

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from blimp_learning.bag.provenance import LOOP_TOPICS
from blimp_learning.evaluation.loop import held_out_set, rmse
from blimp_learning.ros.graph import build_graph
from blimp_learning.ros.parameters import STATE_QOS

CONFIG = Path(__file__).resolve().parents[1] / 'config'
DURATION = 75.0   # 64 active, 3 and 2 targets reached (the asserts below held at 60 s, 1 reached)
REPLAY = 35.0     # the second flight of the reproducibility check: the first's first 35 s


def run_loop(graph, seed, bag_dir=None, duration=DURATION, snapshot=None):
    """Fly ``duration`` s; ``snapshot``, if given, receives the active set's inputs at REPLAY s."""
    nodes = build_graph(graph.context, CONFIG, bag_dir, seed)
    for node in nodes:
        graph.add(node)
    sim, learner, controller = nodes[:3]
    probe = graph.add(Node('probe', context=graph.context))
    commands = []
    probe.create_subscription(Float64MultiArray, '/blimp/motor_cmd',
                              lambda m: commands.append(m.data[0]), STATE_QOS)
    if snapshot is not None:
        assert graph.spin_until(lambda: sim.sim.t >= REPLAY + 1.0, timeout=240)
        snapshot.append(np.array([tr.x for tr in learner.learner.active]))
    assert graph.spin_until(lambda: sim.sim.t >= duration + 1.0, timeout=240)
    return sim, learner, controller, np.array(commands), nodes


def test_closed_loop_learns_reaches_targets_and_is_reproducible(graph, tmp_path):
    half = []   # the active set at REPLAY s, for the second flight
    sim, learner, controller, commands, nodes = run_loop(graph, 3, tmp_path / 'bag', snapshot=half)
    nodes[-1].close_bag()
    active = np.array([tr.x for tr in learner.learner.active])
    assert len(active) >= 6
    assert learner.learner.counts['reached'] > 0
    assert controller.counts['targets_reached'] > 0
    assert len(commands) > 0.9 * DURATION / 0.25
    assert np.all(np.isfinite(commands)) and np.all(np.abs(commands) <= 1.0)
    err = rmse(learner.learner.model, *held_out_set(sim.sim.model, 300, seed=99))
    assert err[0] < 0.02 and err[1] < 0.05, err       # thresholds: measured 0.0014 / 0.011
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
    # The normal loop has one source per topic: no node held, the recorder saw one of each.
    assert all(n.sources.guard.counts['intrusions'] == 0 for n in (sim, learner, controller))
    log = nodes[-1].sources
    assert all(log.most[t] == 1 and len(log.nodes[t]) == 1 for t in LOOP_TOPICS), (log.most, log.nodes)
    # The demo's bag holds what the shipped Foxglove layout shows, and the model map of each cycle.
    from test_foxglove import layout_topics
    from test_model_map import assert_the_demo_bag_maps_the_uncertainty_falling_where_it_flew as maps_fall
    counts = {t: n for t, n in nodes[-1].writer.counts.items() if n}
    assert layout_topics() <= set(counts), counts

    graph.close()
    from conftest import Graph
    graph2 = Graph(graph.context)
    try:
        _, learner2, _, commands2, _ = run_loop(graph2, seed=3, duration=REPLAY)
        active2 = np.array([tr.x for tr in learner2.learner.active])
        assert len(active2) >= 3 and len(commands2) > 0.9 * REPLAY / 0.25
        np.testing.assert_array_equal(active2, half[0])
        np.testing.assert_array_equal(commands2, commands[:len(commands2)])
    finally:
        graph2.close()
    maps_fall(tmp_path / 'bag', learner.config.model_map_size)


def _publications(executor: str, seconds: float, bag_dir=None) -> list:
    """The learner's publications (stamp, target, Jacobians) of a lockstep flight on ``executor``."""
    from blimp_learning.ros.graph import LockstepGraph
    with LockstepGraph(CONFIG, bag_dir, 5, executor=executor) as g:
        sent = []
        publish = g.learner._publish

        def keep(pub, report):
            if pub is not None:
                sent.append((g.learner.get_clock().now().nanoseconds, pub.model_seq, *pub.s_star, *pub.a_star,
                             *np.ravel(pub.A), *np.ravel(pub.B), *pub.f))
            return publish(pub, report)
        g.learner._publish = keep
        while g.sim.sim.t < seconds + 1.0:
            g.spin_once()
        if g.recorder is not None:
            g.recorder.close_bag()
        return sent


def test_the_events_executor_flies_the_lockstep_graph_as_the_single_threaded_one_does(graph, tmp_path):
    events, single = _publications('events', 40.0, tmp_path / 'bag'), _publications('single', 40.0)
    assert len(events) >= 15
    assert np.array_equal(np.array(events), np.array(single))   # bit for bit: the demo's figures stay
    # Its bag replays into a fresh learner with the recorded transitions per cycle (the recorder's
    # order of /clock and the state stamped at a cycle's time: 9 against 10 before).
    from test_replay_learner import learner_node, learner_outputs, recorded_statuses

    from blimp_learning.bag.reader import open_bag, read_run
    from blimp_learning.contract import CLOCK, COMMAND, CONTACT, STATE
    from blimp_learning.ros.replay import BagPlayer, spin_until_idle
    bag = open_bag(tmp_path / 'bag')
    learner = graph.add(learner_node(graph.context, 'paper', 5))
    got = learner_outputs(graph)
    player = BagPlayer(graph.add(Node('player', context=graph.context)), bag,
                       topics=[CONTACT, STATE, COMMAND, CLOCK], clock=False,
                       spin=lambda: spin_until_idle(graph.executor))
    assert player.wait_for_subscribers(10.0, [CONTACT, STATE, COMMAND]) == []
    player.play()
    spin_until_idle(graph.executor)
    recorded = recorded_statuses(read_run(bag))
    assert len(recorded) >= 15 and learner.cycles == len(recorded)
    assert [s['transitions'] for s in got['status']] == [s['transitions'] for s in recorded]
