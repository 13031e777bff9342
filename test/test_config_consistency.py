"""Configuration sets that disagree are loud, the shipped ones agree, and bags carry their physics.

Each case used to run silently wrong: a sim period other than the learner's dt (trained on
0.2 s steps labelled 0.25 s, or no transitions at all), a controller dt other than the
learner's, a bag evaluated against today's config/sim.yaml instead of the physics it was
recorded with, the paper's sim file without a learner or controller to match it.
"""
import json
import shutil
from pathlib import Path

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from blimp_learning.apps import cli
from blimp_learning.bag.reader import open_bag, read_run
from blimp_learning.bag.settings import recorded_sim_model
from blimp_learning.evaluation.loop import held_out_set, rmse
from blimp_learning.params import params_file
from blimp_learning.ros.graph import build_graph

CONFIG = Path(__file__).resolve().parents[1] / 'config'
NODE = {'sim.yaml': 'blimp_sim_node', 'learner.yaml': 'blimp_learner_node',
        'controller.yaml': 'blimp_controller_node', 'recorder.yaml': 'blimp_recorder_node'}


def config_copy(tmp_path, source=CONFIG, **changes):
    """``source``'s four files in tmp_path/cfg with ``changes`` = {'sim.yaml': {'dt': 0.2}, ...}."""
    out = tmp_path / 'cfg'
    out.mkdir()
    for file, node in NODE.items():
        doc = yaml.safe_load((source / file).read_text())
        key = next(k for k in doc if k.rsplit('/', 1)[-1] == node)     # '/**/blimp_sim_node'
        doc[key]['ros__parameters'].update(changes.get(file.replace('.yaml', ''), {}))
        (out / file).write_text(yaml.safe_dump(doc))
    return out


def run_graph(graph, config_dir, until, bag_dir=None, seed=0):
    nodes = build_graph(graph.context, config_dir, bag_dir, seed)
    for node in nodes:
        graph.add(node)
    statuses = []
    probe = graph.add(Node('probe', context=graph.context))
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.extend(m.status), 50)
    sim = nodes[0]
    assert graph.spin_until(lambda: sim.sim.t >= until, timeout=120)
    graph.spin_until(lambda: False, timeout=0.2)     # deliver what is in flight
    return nodes, statuses


def errors_of(statuses, name):
    return [s.message for s in statuses if s.name == name and s.level == DiagnosticStatus.ERROR]


def test_a_sim_period_other_than_the_learners_dt_is_refused_with_an_error(graph, tmp_path):
    # 0.2 s against 0.25 s sits on the edge of the 20 % per-pair tolerance: it used to train on it.
    cfg = config_copy(tmp_path, sim={'dt': 0.2})
    (sim, learner, *_), statuses = run_graph(graph, cfg, until=15.0)
    assert learner.pairer.rejected['stream_period'] > 40
    assert len(learner.learner.buffer) == 0 and learner.pairer.accepted <= 3   # none reached the model
    errors = errors_of(statuses, 'blimp_learning/learner')
    assert errors and 'parameter dt is 0.25 s' in errors[0] and 'every 0.2 s' in errors[0]


def test_a_sim_ten_times_a_second_is_named_not_a_silent_zero(graph, tmp_path):
    cfg = config_copy(tmp_path, sim={'dt': 0.1})
    (sim, learner, *_), statuses = run_graph(graph, cfg, until=10.0)
    assert learner.pairer.accepted == 0
    errors = errors_of(statuses, 'blimp_learning/learner')
    assert errors and 'every 0.1 s' in errors[0]


def test_jacobians_of_another_dt_are_refused_by_the_controller(graph, tmp_path):
    cfg = config_copy(tmp_path, sim={'dt': 0.2}, learner={'dt': 0.2, 'prior_A': [1.0, 0.2, 0.0, 1.0]})
    (sim, learner, controller, *_), statuses = run_graph(graph, cfg, until=10.0)
    graph.spin_until(lambda: errors_of(statuses, 'blimp_learning/controller'), timeout=3.0)  # 1 Hz, wall
    assert learner.pairer.rejected['stream_period'] == 0 and learner.pairer.accepted > 30
    assert controller.counts['rejected_jacobians_dt'] > 0 and controller.model_seq is None
    assert controller.fallback == 'dt_mismatch'
    errors = errors_of(statuses, 'blimp_learning/controller')
    assert errors and all(e == 'dt_mismatch' for e in errors)


def test_a_bag_is_evaluated_with_the_physics_and_the_controller_it_was_recorded_with(graph, tmp_path,
                                                                                    capsys):
    shipped = params_file.node_parameters(CONFIG / 'sim.yaml', 'blimp_sim_node')['k_T']
    k_T = 2 * shipped      # the evaluation must not use the shipped value
    cfg = config_copy(tmp_path, sim={'k_T': k_T}, controller={'tolerance': [0.25, 0.25]})
    bag = tmp_path / 'bag'
    nodes, statuses = run_graph(graph, cfg, until=30.0, bag_dir=bag)
    nodes[-1].close_bag()
    physics = [dict((kv.key, kv.value) for kv in s.values) for s in statuses if s.name == 'blimp_sim/physics']
    assert physics and json.loads(physics[0]['config'])['k_T'] == k_T
    assert recorded_sim_model(read_run(open_bag(bag))).k_T == k_T
    assert cli.main(['eval', str(bag), '--no-plot', '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert 'noise-free points of the sim settings recorded in the bag' in out
    # The tracking tolerance the controller recorded, not the shipped controller.yaml's [0.05, 0.05].
    assert 'controller tolerance [0.25, 0.25] of the controller settings recorded in the bag)' in out
    assert cli.main(['eval', str(bag), '--no-plot', '--out', str(tmp_path), '--controller-config',
                     str(CONFIG / 'controller.yaml')]) == 0
    tracking = next(line for line in capsys.readouterr().out.splitlines() if line.startswith('tracking'))
    assert tracking.startswith('tracking (controller tolerance [0.05, 0.05] of ')
    assert 'controller.yaml)' in tracking


def test_the_paper_config_set_runs_and_learns(graph, tmp_path):
    cfg = tmp_path / 'paper'
    shutil.copytree(CONFIG / 'paper', cfg)
    (sim, learner, controller, *_), statuses = run_graph(graph, cfg, until=100.0)
    assert sim.sim.model.dt == 0.2 and learner.config.dt == 0.2 and controller.config.dt == 0.2
    assert learner.pairer.rejected['stream_period'] == 0 and controller.counts['rejected_jacobians_dt'] == 0
    assert len(learner.learner.active) >= 6 and learner.learner.fitted
    X, S1 = held_out_set(sim.sim.model, 300, seed=5)
    err = rmse(learner.learner.model, X, S1)
    nominal = np.sqrt(np.mean((learner.config.nominal(X[:, :2], X[:, 2:]) - S1) ** 2, axis=0))
    assert np.all(np.isfinite(err))
    assert err[1] < nominal[1], (err, nominal)      # the GP improves on the nominal model's hdot
    assert not errors_of(statuses, 'blimp_learning/learner')
