"""The learner node over real DDS: pairing, publishing, resuming, off-thread cycles, parameters."""
import threading
import time

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from blimp_learning.evaluation.loop import ClosedLoop
from blimp_learning.online import viable
from blimp_learning.online.config import LearnerConfig
from blimp_learning.online.viable import published_predict
from blimp_learning.ros import msgs
from blimp_learning.ros.learner_node import LearnerNode
from blimp_learning.ros.parameters import LATCHED_QOS, STATE_QOS, ConfigError
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation


class Driver:
    """Publishes states and commands like the sim and controller; hears targets and Jacobians."""

    def __init__(self, graph):
        self.node = graph.add(Node('driver', context=graph.context))
        self.state = self.node.create_publisher(Odometry, '/blimp/state', STATE_QOS)
        self.cmd = self.node.create_publisher(Float64MultiArray, '/blimp/motor_cmd', STATE_QOS)
        self.targets, self.jacobians = [], []
        self.node.create_subscription(Float64MultiArray, '/blimp/learner/target',
                                      lambda m: self.targets.append(msgs.target_from_msg(m)), LATCHED_QOS)
        self.node.create_subscription(Float64MultiArray, '/blimp/learner/jacobians',
                                      lambda m: self.jacobians.append(msgs.jacobians_from_msg(m)),
                                      LATCHED_QOS)


def start(graph, **params):
    learner = graph.add(LearnerNode(context=graph.context,
                                    parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
    driver = Driver(graph)
    assert graph.spin_until(lambda: driver.state.get_subscription_count() > 0
                            and driver.cmd.get_subscription_count() > 0, 10)
    return learner, driver


def feed(graph, driver, learner, steps):
    """Publish (t, s, a) steps and wait until the learner has seen every state."""
    n0 = learner.pairer.accepted + sum(learner.pairer.rejected.values())
    for t, s, a in steps:
        driver.cmd.publish(msgs.command_to_msg(a))
        driver.state.publish(msgs.state_to_msg(t, s))
        graph.spin_until(lambda: False, 0.005)
    return graph.spin_until(lambda: learner.pairer.accepted + sum(learner.pairer.rejected.values())
                            >= n0 + len(steps) - 1, 10)


def test_pairs_transitions_and_counts_rejections(graph):
    learner, driver = start(graph, inline_cycle=True, retrain_period=100.0)
    steps = [(0.25 * k, [0.01 * k, 0.04], 0.1) for k in range(10)]
    steps += [(0.25 * 3, [0.0, 0.0], 0.1), (1.0, [0.0, 0.0], 0.1)]    # clock jumps back (restart)
    steps += [(1.25, [5.0, 0.0], 0.1)]                                  # outside the box
    assert feed(graph, driver, learner, steps)
    assert learner.pairer.accepted == 10
    assert learner.pairer.rejected['time_backwards'] == 1
    assert learner.pairer.rejected['outside_box'] == 1
    assert len(learner.pending) == 10
    driver.cmd.publish(msgs.command_to_msg([0.1, 0.2]))
    assert graph.spin_until(lambda: learner.pairer.rejected['bad_command'] == 1, 10)


def saved_state(tmp_path):
    model = BlimpHeave.realistic()
    loop = ClosedLoop(Simulation(model, [0.0, 0.0], 0, CommandHold([0.0], 1.0)),
                      LearnerConfig(noise_floor=0.01, n_candidates=300))
    loop.run(60.0)
    path = tmp_path / 'learner.npz'
    loop.learner.save(path)
    return path, loop.learner


def test_resumes_from_a_saved_model_and_late_joiners_get_the_latched_target(graph, tmp_path):
    path, core = saved_state(tmp_path)
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        Parameter('load_path', value=str(path)), Parameter('inline_cycle', value=True),
        Parameter('retrain_period', value=0.1), Parameter('noise_floor', value=0.01),
        Parameter('n_candidates', value=300)]))
    assert len(learner.learner.active) == len(core.active) and learner.learner.fitted
    assert graph.spin_until(lambda: learner.last_publication is not None, 20)
    driver = Driver(graph)                  # joins after the publication
    assert graph.spin_until(lambda: driver.targets and driver.jacobians, 10)
    (_, seq_t, s_star, a_star), (_, seq_j, dt, A, B, f, f_ends, braking) = (driver.targets[-1],
                                                                      driver.jacobians[-1])
    f_model = learner.learner.model.predict(s_star, a_star)[0]
    np.testing.assert_allclose(f, f_model, atol=1e-9)
    assert seq_t == seq_j and dt == 0.25
    A2, B2, f2 = learner.learner.model.linearize(s_star, a_star)
    np.testing.assert_allclose(A, A2, atol=1e-9)
    np.testing.assert_allclose(B, B2, atol=1e-9)
    assert B[1, 0] > 0                      # more thrust, more upward speed
    # The action's ends are the model's s' at a = ±1; the braking is viable.braking's, at the box's h edges.
    ends = learner.learner.model.predict(np.repeat(s_star[None], 2, axis=0), np.array([[-1.0], [1.0]]))[0]
    np.testing.assert_allclose(f_ends, ends, atol=1e-9)
    predict = published_predict(learner.learner.model)
    np.testing.assert_allclose(braking, viable.braking(predict, -1.0, 1.0, -1.0, 1.0, 0.25), atol=1e-9)
    assert np.all(braking > 0)


def test_saves_on_close(graph, tmp_path):
    path, _ = saved_state(tmp_path)
    out = tmp_path / 'out.npz'
    learner = LearnerNode(context=graph.context, parameter_overrides=[
        Parameter('load_path', value=str(path)), Parameter('model_path', value=str(out))])
    learner.close()
    learner.destroy_node()
    assert out.is_file()
    assert np.load(out)['S'].shape == np.load(path)['S'].shape


def test_state_callbacks_keep_flowing_during_an_off_thread_cycle(graph):
    learner, driver = start(graph, inline_cycle=False, retrain_period=0.2)
    in_cycle = threading.Event()
    original = learner.learner.cycle

    def slow_cycle(t):
        in_cycle.set()
        time.sleep(1.0)                     # a long fit, as on the robot at large active sets
        return original(t)

    learner.learner.cycle = slow_cycle
    assert graph.spin_until(in_cycle.is_set, 10)
    assert feed(graph, driver, learner, [(0.25 * k, [0.0, 0.0], 0.0) for k in range(8)])
    assert learner._future is not None and not learner._future.done()   # still fitting ...
    assert learner.pairer.accepted == 7                                   # ... and pairing went on
    assert graph.spin_until(lambda: learner.cycles >= 1, 10)


@pytest.mark.parametrize('name,value,match', [
    ('retrain_period', -1.0, 'retrain_period'), ('x_hi', [-2.0, 0.6, 1.0], 'x_hi'),
    ('rule', 'nope', 'rule'), ('n_initial', 1, 'n_initial'),
])
def test_bad_parameters_fail_fast_and_are_rejected_at_run_time(graph, name, value, match):
    with pytest.raises(ConfigError, match=f'parameter {match}'):
        LearnerNode(context=graph.context, parameter_overrides=[Parameter(name, value=value)])
    learner = graph.add(LearnerNode(context=graph.context))
    result = learner.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and match in result.reason
    assert learner.set_parameters([Parameter('rule', value='random')])[0].successful
    assert learner.learner.config.rule == 'random'


def test_the_renamed_parameter_target_is_refused_naming_model_output(graph):
    # rclpy ignores an undeclared parameter: a params file written before the rename would
    # otherwise run with the default output whatever it said.
    with pytest.raises(ConfigError, match='parameter target: renamed model_output'):
        LearnerNode(context=graph.context, parameter_overrides=[Parameter('target', value='delta')])
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        Parameter('model_output', value='delta')]))
    assert learner.learner.config.model_output == 'delta'
    result = learner.set_parameters([Parameter('target', value='next')])[0]
    assert not result.successful and learner.learner.config.model_output == 'delta'


def test_a_corrupt_saved_model_is_a_clear_start_up_error(graph, tmp_path):
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'garbage')
    with pytest.raises(ConfigError, match='parameter load_path'):
        LearnerNode(context=graph.context, parameter_overrides=[Parameter('load_path', value=str(bad))])


def test_a_failing_cycle_or_save_is_counted_and_the_node_goes_on(graph, tmp_path):
    blocked = tmp_path / 'file'
    blocked.write_text('x')
    learner, driver = start(graph, inline_cycle=True, retrain_period=0.1,
                            model_path=str(blocked / 'learner.npz'), save_period=0.1)
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    errors = []
    driver.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: errors.extend(
        st.message for st in m.status if st.level == DiagnosticStatus.ERROR), 10)

    def broken(t):
        raise RuntimeError('cycle exploded')
    real, learner.learner.cycle = learner.learner.cycle, broken
    assert graph.spin_until(lambda: learner.learner.counts['cycle_failed'] >= 2, 10)   # no exception out
    assert graph.spin_until(lambda: any('cycle failed' in e and 'exploded' in e for e in errors), 10)
    assert graph.spin_until(lambda: learner.learner.counts['save_failed'] >= 1, 10)    # unwritable path
    assert learner.log.logged['save_failed'] == 1
    learner.learner.cycle = real
    assert graph.spin_until(lambda: learner.last_publication is not None, 10)
    assert feed(graph, driver, learner, [(0.25 * k, [0.0, 0.0], 0.0) for k in range(3)])
    assert learner.pairer.accepted == 2


def _another(name, value, tmp_path):
    """A valid value other than ``value`` for the learner parameter ``name``."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, str):
        return {'rule': 'random', 'model_output': 'delta'}.get(name, str(tmp_path / f'{name}.npz'))
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 1.5 if value > 0 else 0.5
    return [v * 1.5 for v in value]


def test_every_parameter_is_applied_at_run_time_or_refused_as_read_only(ros_context, tmp_path):
    from dataclasses import fields

    from blimp_learning.ros.learner_node import FIXED_AT_START, LearnerNodeConfig
    node = LearnerNode(context=ros_context, parameter_overrides=[Parameter('inline_cycle', value=True)])
    try:
        applied, refused = [], []
        for f in fields(LearnerNodeConfig):
            old = node.get_parameter(f.name).value
            new = _another(f.name, getattr(node.config, f.name), tmp_path)
            result = node.set_parameters([Parameter(f.name, value=new)])[0]
            if f.name in FIXED_AT_START:
                assert not result.successful and 'read-only' in result.reason, (f.name, result.reason)
                assert node.get_parameter(f.name).value == old
                refused.append(f.name)
                continue
            assert result.successful, (f.name, result.reason)
            expected = tuple(new) if isinstance(new, list) else new
            assert getattr(node.config, f.name) == expected, f.name
            if f.name in LearnerConfig.__dataclass_fields__:
                assert getattr(node.learner.config, f.name) == expected, f.name   # runs as recorded
            applied.append(f.name)
        assert 'n_initial' in applied and 'max_active' in applied and 'x_lo' in refused and 'seed' in refused
        assert node.learner.config.n_initial == 5
    finally:
        node.destroy_node()
