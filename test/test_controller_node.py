"""The controller node over real DDS: tracking, model_seq pairing and every fallback."""
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from config_copy import edited_config
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from blimp_learning.bag.settings import EvalError, controller_settings
from blimp_learning.control.config import ControllerConfig
from blimp_learning.control.lqr import RunupParams
from blimp_learning.control.mpc_params import SIM_TIME_LIMIT
from blimp_learning.evaluation.loop import ClosedLoop
from blimp_learning.online.config import LearnerConfig
from blimp_learning.params.params_file import ParamsFileError
from blimp_learning.ros import msgs
from blimp_learning.ros.controller_node import ControllerNode
from blimp_learning.ros.parameters import LATCHED_QOS, STATE_QOS, ConfigError
from blimp_learning.ros.sim_node import parameter_overrides_from_yaml
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

CONFIG = Path(__file__).resolve().parents[1] / 'config'

DT = 0.25
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[0.0], [0.04]])


class Peer:
    """Stands in for the sim and the learner: publishes state, target, Jacobians; hears commands."""

    def __init__(self, graph):
        self.node = graph.add(Node('peer', context=graph.context))
        self.state = self.node.create_publisher(Odometry, '/blimp/state', STATE_QOS)
        self.target = self.node.create_publisher(Float64MultiArray, '/blimp/learner/target', LATCHED_QOS)
        self.jac = self.node.create_publisher(Float64MultiArray, '/blimp/learner/jacobians', LATCHED_QOS)
        self.commands = []
        self.node.create_subscription(Float64MultiArray, '/blimp/motor_cmd',
                                      lambda m: self.commands.append(list(m.data)), STATE_QOS)

    def send_model(self, seq, s_star, a_star, A=A, B=B, f=None, t=None, f_ends=None, braking=None):
        f = A @ s_star + B @ a_star if f is None else f
        t = self.node.get_clock().now().nanoseconds * 1e-9 if t is None else t
        self.target.publish(msgs.target_to_msg(t, seq, s_star, a_star))
        self.jac.publish(msgs.jacobians_to_msg(t, seq, DT, A, B, f, f_ends, braking))


def start(graph, params=None, **more):
    """The controller node (the LQR tracker unless ``controller`` is given: most tests here are its)."""
    overrides = [Parameter(k, value=v) for k, v in {'controller': 'lqr', **(params or {}), **more}.items()]
    ctrl = graph.add(ControllerNode(context=graph.context, parameter_overrides=overrides))
    peer = Peer(graph)
    assert graph.spin_until(lambda: peer.state.get_subscription_count() > 0
                            and peer.jac.get_subscription_count() > 0, 10)
    return ctrl, peer


def step(graph, peer, s, t=0.0):
    n = len(peer.commands)
    peer.state.publish(msgs.state_to_msg(t, s))
    assert graph.spin_until(lambda: len(peer.commands) > n, 10)
    return peer.commands[-1][0]


def test_without_a_model_the_safe_command_is_published(graph):
    ctrl, peer = start(graph, safe_command=0.2)
    assert step(graph, peer, [0.0, 0.0]) == 0.2
    assert ctrl.fallback == 'no_model'


def test_tracks_target_and_applies_a_star_inside_tolerance(graph):
    ctrl, peer = start(graph)
    peer.send_model(1, np.array([0.5, 0.0]), np.array([0.3]))
    assert graph.spin_until(lambda: ctrl.model_seq == 1, 10)
    a_far = step(graph, peer, [-0.5, 0.0])
    assert 0 < a_far <= 1.0            # below the target: push up
    assert step(graph, peer, [0.5, 0.01]) == pytest.approx(0.3)
    assert ctrl.counts['targets_reached'] == 1


def test_jacobians_of_another_sequence_are_not_used(graph):
    ctrl, peer = start(graph)
    peer.target.publish(msgs.target_to_msg(0.0, 5, [0.5, 0.0], [0.0]))
    peer.jac.publish(msgs.jacobians_to_msg(0.0, 6, DT, A, B, np.zeros(2)))
    graph.spin_until(lambda: False, 0.5)
    assert ctrl.model_seq is None
    assert step(graph, peer, [0.0, 0.0]) == 0.0


def test_uncontrollable_model_is_rejected_with_safe_command(graph):
    ctrl, peer = start(graph, safe_command=-0.1)
    peer.send_model(2, np.array([0.0, 0.0]), np.array([0.0]), B=np.zeros((2, 1)))
    assert graph.spin_until(lambda: ctrl.counts['rejected_model'] == 1, 10)
    assert step(graph, peer, [0.0, 0.0]) == -0.1
    assert ctrl.fallback == 'rejected_model'


def test_stale_model_falls_back(graph):
    ctrl, peer = start(graph, model_timeout=1.0)
    peer.send_model(3, np.array([0.5, 0.0]), np.array([0.0]), t=0.0)
    assert graph.spin_until(lambda: ctrl.model_seq == 3, 10)
    # wall-clock node: "now" is far past the Jacobians' stamp 0.0
    assert step(graph, peer, [0.0, 0.0]) == 0.0
    assert ctrl.fallback == 'stale_model'


def test_bad_state_and_target_outside_box_are_counted(graph):
    ctrl, peer = start(graph)
    peer.state.publish(msgs.state_to_msg(0.0, [np.nan, 0.0]))
    peer.target.publish(msgs.target_to_msg(0.0, 9, [5.0, 0.0], [0.0]))
    assert graph.spin_until(lambda: ctrl.counts['rejected_state'] == 1
                            and ctrl.counts['rejected_target'] == 1, 10)
    assert peer.commands == []


def test_target_at_speed_is_run_up_to_and_far_outside_the_box_recovers(graph):
    ctrl, peer = start(graph, {'runup.scale': 2.0, 'runup.recover_margin': [1.0, 0.5]})
    assert ctrl.tracker.params.scale == 2.0 and ctrl.tracker.params.recover_margin == (1.0, 0.5)
    peer.send_model(4, np.array([-0.28, -0.56]), np.array([0.0]))
    assert graph.spin_until(lambda: ctrl.model_seq == 4, 10)
    assert ctrl.tracker.law.s_runup[0] > -0.28          # ḣ* < 0: the run-up point is above h*
    assert step(graph, peer, [-0.8, 0.0]) > 0            # below h*: climb to the run-up point first
    assert ctrl.tracker.phase == 'runup'
    assert step(graph, peer, [-2.5, 0.0]) > 0            # far below the box: recover upwards
    assert ctrl.tracker.phase == 'recover'


def test_runup_off_gives_the_plain_law(graph):
    ctrl, peer = start(graph, {'runup.enabled': False})
    peer.send_model(4, np.array([-0.28, -0.56]), np.array([0.0]))
    assert graph.spin_until(lambda: ctrl.model_seq == 4, 10)
    assert ctrl.tracker.law.s_runup is None
    assert step(graph, peer, [-0.8, 0.0]) < 0            # the ill-posed push towards ḣ*


def test_stalled_state_stream_gets_one_safe_command(graph):
    ctrl, peer = start(graph, state_timeout=0.3, safe_command=0.05)
    step(graph, peer, [0.0, 0.0])
    n = len(peer.commands)
    assert graph.spin_until(lambda: ctrl.counts['state_stalls'] == 1, 10)
    assert graph.spin_until(lambda: len(peer.commands) == n + 1, 5)
    assert peer.commands[-1] == [0.05]


@pytest.mark.parametrize('name,value,match', [
    ('Q', [1.0, -1.0], 'Q must be symmetric positive semi-definite'),
    ('R', [0.0], 'R must be symmetric positive definite'),
    ('x_hi', [-2.0, 0.6, 1.0], 'x_hi'),
    ('model_timeout', -1.0, 'model_timeout'),
    ('runup.scale', 0.0, 'runup.scale'),
    ('runup.recover_margin', [0.2, 0.4], 'runup.recover_margin'),
    ('runup.tolerance', [0.1], 'runup.tolerance'),
])
def test_bad_parameters_fail_fast_and_are_rejected_at_run_time(graph, name, value, match):
    with pytest.raises(ConfigError, match=match):
        ControllerNode(context=graph.context, parameter_overrides=[Parameter(name, value=value)])
    ctrl = graph.add(ControllerNode(context=graph.context))
    before = ctrl.config
    result = ctrl.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and match.split()[0] in result.reason
    assert ctrl.config == before
    ok = ctrl.set_parameters([Parameter('safe_command', value=0.1)])[0]
    assert ok.successful and ctrl.config.safe_command == 0.1


def test_target_and_jacobians_pair_only_from_one_publication(graph):
    # A restarted learner reuses model_seqs: the old Jacobians of seq 5 must not meet its new target.
    ctrl, peer = start(graph)
    s_star, a_star = np.array([0.5, 0.0]), np.array([0.0])
    peer.jac.publish(msgs.jacobians_to_msg(1.0, 5, DT, A, B, A @ s_star))
    assert graph.spin_until(lambda: ctrl.counts['received_jacobians'] == 1, 10)
    peer.target.publish(msgs.target_to_msg(2.0, 5, s_star, a_star))
    assert graph.spin_until(lambda: ctrl.counts['received_target'] == 1, 10)
    assert ctrl.model_seq is None
    peer.jac.publish(msgs.jacobians_to_msg(2.0, 5, DT, A, B, A @ s_star))
    assert graph.spin_until(lambda: ctrl.model_seq == 5, 10)


OLD_RUNUP = """/**/blimp_controller_node:
  ros__parameters:
    Q: [10.0, 1.0]
    {line}
"""


@pytest.mark.parametrize('line,old,new', [
    ('runup_scale: 2.0', 'runup_scale', 'runup.scale'),
    ('runup: false', 'runup', 'runup.enabled'),
    ('recover_margin: [1.0, 0.5]', 'recover_margin', 'runup.recover_margin'),
])
def test_a_params_file_with_a_run_up_setting_under_its_old_name_is_refused(graph, tmp_path, line, old, new):
    # rclpy ignores an undeclared parameter: the file would otherwise run on the default run-up.
    path = tmp_path / 'controller.yaml'
    path.write_text(OLD_RUNUP.format(line=line))
    with pytest.raises(ParamsFileError, match=f'^{re.escape(str(path))}:4: parameter {old}: renamed {new}$'):
        parameter_overrides_from_yaml(str(path), 'blimp_controller_node')
    value = yaml.safe_load(line)[old]    # the node itself refuses it too, given as an override
    with pytest.raises(ConfigError, match=f'^parameter {old}: renamed {new}$'):
        ControllerNode(context=graph.context, parameter_overrides=[Parameter(old, value=value)])
    ctrl = graph.add(ControllerNode(context=graph.context))
    result = ctrl.set_parameters([Parameter(old, value=2.0)])[0]
    assert not result.successful and ctrl.config.runup.scale == 1.5


EDITS = {'Q': [4.0, 1.0, 1.0, 2.0], 'R': [0.5], 'tolerance': [0.1, 0.2], 'x_lo': [-0.8, -0.5, -1.0],
         'safe_command': 0.1, 'model_timeout': 4.0, 'runup.scale': 2.0, 'runup.min_speed': 0.2,
         'runup.margin': 0.1, 'runup.tolerance': [0.2, 0.15], 'runup.recover_inset': 0.3,
         'runup.hold_limit': 0.5, 'runup.nominal_authority': 0.05, 'controller': 'lqr'}


def numpy_loop(controller=None, **learner):
    return ClosedLoop(Simulation(BlimpHeave.realistic(), [0.0, 0.0], 0, CommandHold([0.0], 1.0)),
                      LearnerConfig(**learner), controller)


@pytest.mark.parametrize('edit', [{}, EDITS])
def test_the_numpy_loop_reads_the_controller_yaml_as_the_node_does(graph, tmp_path, edit):
    path = edited_config(tmp_path, {'controller.yaml': edit}) / 'controller.yaml'
    ctrl = graph.add(ControllerNode(context=graph.context, parameter_overrides=parameter_overrides_from_yaml(
        str(path), 'blimp_controller_node')))
    loop = numpy_loop(controller_settings(path))
    # on sim time the loop lifts OSQP's time limit, as the demo's graph does for the node
    sim_time = replace(ctrl.config, mpc=replace(ctrl.config.mpc, time_limit=SIM_TIME_LIMIT))
    assert loop.controller == sim_time and ctrl.config.mpc.time_limit < SIM_TIME_LIMIT
    assert type(loop.tracker) is type(ctrl.tracker)    # the MPC by default, the LQR tracker as edited
    for name in ('Q', 'R', 'tolerance', 'dt', 'box_lo', 'box_hi') + (('K_hold',) if edit else ()):
        np.testing.assert_equal(getattr(loop.tracker, name), getattr(ctrl.tracker, name), err_msg=name)
    assert loop.tracker.params == (sim_time.mpc if not edit else ctrl.tracker.params)
    for name in ('lo', 'hi', 'safe_command', 'model_timeout'):
        np.testing.assert_equal(getattr(loop.supervisor, name), getattr(ctrl.supervisor, name), err_msg=name)
    if edit:
        np.testing.assert_array_equal(loop.tracker.Q, [[4.0, 1.0], [1.0, 2.0]])
        assert loop.tracker.params.scale == 2.0 and loop.supervisor.model_timeout == 4.0


def test_a_run_up_setting_in_the_controller_yaml_changes_the_numpy_loops_tracker(tmp_path):
    edits = {'runup.scale': 3.0, 'controller': 'lqr'}
    path = edited_config(tmp_path, {'controller.yaml': edits}) / 'controller.yaml'
    edited = numpy_loop(controller_settings(path)).tracker
    default = numpy_loop(ControllerConfig(controller='lqr')).tracker
    assert edited.params.scale == 3.0 and default.params.scale == 1.5
    # The same model of a target at speed: the run-up distance grows with the scale.
    model = (np.array([[1.0, 0.25], [0.0, 0.99]]), np.array([0.0, 0.04]), np.array([0.1, 0.4]),
             np.array([0.0, 0.4]), np.array([0.3]))
    h_default, h_edited = (t.compute_law(*model).s_runup[0] for t in (default, edited))
    assert h_edited < h_default < 0.0


@pytest.mark.parametrize('edit, message', [
    ({'R': [1.0, 2.0]}, 'parameter R: expected 1'),
    ({'runup.scale': -1.0}, 'parameter runup.scale: must be'),
    ({'runup.recover_margin': [0.2, 0.4]}, 'parameter runup.recover_margin: its h entry must exceed'),
    ({'runup.enabled': 'yes'}, 'parameter runup.enabled: expected true or false'),
    ({'x_hi': [1.0, 0.6]}, 'parameter x_lo: must have 3 values|parameter x_hi: must have 3 values'),
    ({'safe_command': 2.0}, 'parameter safe_command: must be in'),
    ({'model_timeout': 0}, 'parameter model_timeout: must be positive'),
    ({'dt': 'fast'}, 'parameter dt: expected a number'),
    ({'runup_scale': 2.0}, 'parameter runup_scale: renamed runup.scale'),
])
def test_the_numpy_loop_reader_refuses_what_the_node_refuses_naming_the_parameter(tmp_path, edit, message):
    path = edited_config(tmp_path, {'controller.yaml': edit}) / 'controller.yaml'
    with pytest.raises(EvalError, match=f'^{re.escape(str(path))}(:[0-9]+)?: ({message})'):
        controller_settings(path)


def test_the_numpy_loop_reader_defaults_a_missing_parameter(tmp_path):
    path = tmp_path / 'controller.yaml'
    path.write_text(OLD_RUNUP.format(line='tolerance: [0.1, 0.1]'))
    settings = controller_settings(path)   # R and the run-up left out: the node's defaults
    assert settings.R == (1.0,) and settings.runup == RunupParams() and settings.tolerance == (0.1, 0.1)


def test_the_numpy_loop_refuses_a_controller_dt_other_than_the_learners():
    with pytest.raises(ValueError, match='^parameter dt: '):
        numpy_loop(ControllerConfig(dt=0.2))
    assert numpy_loop(ControllerConfig(dt=0.2), dt=0.2).tracker.dt == 0.2


def test_the_default_mpc_plans_by_the_action_ends_and_the_braking_it_receives(graph):
    ctrl, peer = start(graph, {'mpc.time_limit': SIM_TIME_LIMIT}, controller='mpc')   # not the load's
    s_star, a_star = np.array([0.6, 0.25]), np.array([0.9])
    f = A @ s_star + B @ a_star
    ends = np.array([f + B[:, 0] * (-1.0 - 0.9) * 0.6, f + B[:, 0] * 0.1])   # the weaker reverse thrust
    peer.send_model(5, s_star, a_star, f=f, f_ends=ends, braking=[0.08, 0.15])
    assert graph.spin_until(lambda: ctrl.model_seq == 5, 10)
    law = ctrl.tracker.law
    assert law.braking.tolist() == [0.08, 0.15]
    np.testing.assert_allclose(law.B_lo, 0.6 * B)       # the secant down to a_min
    np.testing.assert_allclose(law.B_hi, B)
    a = step(graph, peer, [0.3, 0.45])                  # fast below it: brakes, inside the envelope
    assert -1.0 <= a < a_star[0] and ctrl.tracker.counts['solved'] == 1
