"""Parameters: bad start-up values fail fast naming the parameter; bad run-time values are refused.

Run time goes through each node's parameter *service* over DDS (rclpy's AsyncParameterClient in
another node), as ``ros2 param set`` would: the reply must say why, ``get_parameters`` must
still return the old value and the node must still run with its old configuration. A good value
sent the same way must be accepted and applied. The entry points are also started as processes
with a bad value: exit status 1, one message naming the parameter, no traceback.
"""
import os
import subprocess

import pytest
from entry_points import executable
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from blimp_learning.bag.writer import BagWriteError
from blimp_learning.ros.controller_node import ControllerNode
from blimp_learning.ros.learner_node import LearnerNode
from blimp_learning.ros.parameters import ConfigError
from blimp_learning.ros.recorder_node import RecorderNode
from blimp_learning.ros.sim_node import BlimpSimNode, SimConfigError

# node, parameter, bad value, what the reason must say
BAD = {
    'controller': [
        ('Q', [1.0, -1.0], 'Q must be symmetric positive semi-definite'),
        ('Q', [1.0, 2.0, 0.0, 1.0], 'Q must be symmetric'),
        ('R', [-1.0], 'R must be symmetric positive definite'),
        ('x_lo', [1.0, 0.6, 1.0], 'x_hi: must exceed x_lo'),
        ('model_timeout', -1.0, 'model_timeout: must be positive'),
        ('state_timeout', -0.5, 'state_timeout: must be positive'),
        ('safe_command', 1.5, 'safe_command: must be in [-1, 1]'),
        ('diagnostics_period', 2.0, 'read-only parameter: diagnostics_period'),
    ],
    'learner': [
        ('n_initial', 1, 'n_initial: must be at least 2'),
        ('retrain_period', -2.5, 'read-only parameter: retrain_period'),
        ('save_period', 0.0, 'save_period: must be positive'),
        ('rule', 'nope', 'rule: must be one of'),
        ('max_active', 3, 'max_active: must exceed n_initial'),
        ('target_timeout', -1.0, 'target_timeout: must be positive'),
        ('x_lo', [-2.0, -0.6, -1.0], 'read-only parameter: x_lo'),      # valid, but read once
        ('refit_every', 'four', 'refit_every: expected an integer'),
    ],
    'sim': [
        ('dt', -0.25, 'parameter dt: the period of a timer'),
        ('real_time_factor', -1.0, 'parameter real_time_factor: must be'),
        ('c2', -0.5, "'c2'"),
        ('seed', 3, 'read-only'),
    ],
    'recorder': [
        ('flush_period', -1.0, 'read-only'),
        ('chunk_size', 10, 'read-only'),
    ],
}
GOOD = {'controller': ('safe_command', 0.1, lambda n: n.config.safe_command == 0.1),
        'learner': ('rule', 'random', lambda n: n.learner.config.rule == 'random'),
        'sim': ('c2', 0.6, lambda n: n.sim.model.c2 == 0.6),
        'recorder': None}


def make_nodes(context, tmp_path):
    return {'controller': ControllerNode(context=context),
            'learner': LearnerNode(context=context),
            'sim': BlimpSimNode(context=context, start_timer=False),
            'recorder': RecorderNode(context=context, parameter_overrides=[
                Parameter('output_dir', value=str(tmp_path / 'bag'))])}


def call(graph, future, timeout=10.0):
    assert graph.spin_until(future.done, timeout), 'no reply from the parameter service'
    return future.result()


def test_run_time_changes_through_the_parameter_service(graph, tmp_path):
    nodes = {k: graph.add(n) for k, n in make_nodes(graph.context, tmp_path).items()}
    tool = graph.add(Node('param_tool', context=graph.context))
    clients = {k: AsyncParameterClient(tool, n.get_name()) for k, n in nodes.items()}
    assert graph.spin_until(lambda: all(c.services_are_ready() for c in clients.values()), 15)
    refused = 0
    for key, cases in BAD.items():
        node, client = nodes[key], clients[key]
        for name, value, reason in cases:
            old = node.get_parameter(name).value
            result = call(graph, client.set_parameters([Parameter(name, value=value)])).results[0]
            assert not result.successful, (key, name, value)
            assert reason in result.reason, (key, name, result.reason)
            got = call(graph, client.get_parameters([name])).values[0]
            assert parameter_value_to_python(got) == old, (key, name)
            refused += 1
        if GOOD[key] is not None:
            name, value, applied = GOOD[key]
            result = call(graph, client.set_parameters([Parameter(name, value=value)])).results[0]
            assert result.successful, (key, result.reason)
            assert applied(node) and node.get_parameter(name).value == value
    assert refused == sum(len(c) for c in BAD.values())
    # The old configuration is the one in force.
    assert nodes['controller'].config.Q == (10.0, 1.0) and nodes['controller'].config.model_timeout == 10.0
    assert nodes['learner'].pairer.x_hi.tolist() == [1.0, 0.6, 1.0]
    assert nodes['learner'].config.retrain_period == 2.5
    assert nodes['sim'].sim.model.dt == 0.25


@pytest.mark.parametrize('factory,name,value,error', [
    (ControllerNode, 'Q', [1.0, -1.0], ConfigError), (ControllerNode, 'state_timeout', -1.0, ConfigError),
    (ControllerNode, 'x_hi', [-1.0, -0.6, -1.0], ConfigError),
    (LearnerNode, 'retrain_period', -1.0, ConfigError), (LearnerNode, 'rule', 'best', ConfigError),
    (LearnerNode, 'x_lo', [2.0, -0.6, -1.0], ConfigError), (LearnerNode, 'dt_tolerance', -0.1, ConfigError),
    (BlimpSimNode, 'command_timeout', -1.0, SimConfigError),
    (RecorderNode, 'flush_period', -1.0, BagWriteError), (RecorderNode, 'queue_depth', 0, BagWriteError),
])
def test_bad_start_up_values_fail_fast_naming_the_parameter(ros_context, tmp_path, factory, name, value,
                                                            error):
    overrides = [Parameter(name, value=value)]
    if factory is RecorderNode:
        overrides.append(Parameter('output_dir', value=str(tmp_path / 'bag')))
    kwargs = {'start_timer': False} if factory is BlimpSimNode else {}
    with pytest.raises(error, match=name):
        factory(context=ros_context, parameter_overrides=overrides, **kwargs)
    assert not (tmp_path / 'bag').exists()       # the recorder refused before creating anything


def test_entry_points_exit_1_with_one_line_naming_the_parameter(ros_domain, tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    runs = {'Q': ['blimp_controller_node', '-p', 'Q:=[1.0, -1.0]'],
            'rule': ['blimp_learner_node', '-p', 'rule:=nope'],
            'flush_period': ['blimp_recorder_node', '-p', f'output_dir:={tmp_path / "bag"}',
                             '-p', 'flush_period:=-1.0']}
    procs = {name: subprocess.Popen([executable(argv[0]), '--ros-args', *argv[1:]], env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, argv in runs.items()}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 1, (name, out, err)
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and f'parameter {name}' in lines[0], (name, err)
        assert 'Traceback' not in err + out
