"""The flight room's floor and ceiling (BlimpHeave h_min/h_max): inelastic stops, contacts counted."""
import math

import numpy as np
import pytest

from blimp_sim.dynamics import BlimpHeave, CartPole, ModelError, make_model
from blimp_sim.simulation import CommandHold, Simulation


def test_presets_walls():
    real, paper = BlimpHeave.realistic(), BlimpHeave.paper()
    assert (real.h_min, real.h_max) == (-1.1, 1.1)
    assert (paper.h_min, paper.h_max) == (-math.inf, math.inf) and paper.walls is None
    assert real.walls == (0, 1, -1.1, 1.1)
    assert 'h_min' not in CartPole.paper().params and CartPole.paper().walls is None


def test_full_thrust_stops_at_the_ceiling_and_stays_then_leaves_on_reverse_thrust():
    m = BlimpHeave.realistic(L0=0.0, L0_rate=0.0, L0_walk=0.0, process_noise_std=[0.0, 0.0],
                             sensor_noise_std=[0.0, 0.0])
    sim = Simulation(m, [0.9, 0.0], 0, CommandHold([0.0], 1.0))
    touched = []
    for _ in range(40):   # 10 s of a = 1: ~0.2 m at most 0.7 m/s, the rest at the ceiling
        sim.step([1.0])
        touched.append(sim.last_step_touched)
        assert sim.state[0] <= m.h_max
    assert sim.state[0] == m.h_max and sim.state[1] == 0.0
    assert sim.state[2] == pytest.approx(m.k_T)          # the motor's thrust is not stopped by the wall
    first = touched.index(True)
    assert not any(touched[:first]) and all(touched[first:])   # stays while the thrust pushes up
    assert sim.contacts == 40 - first
    assert sim.last_contact_time == pytest.approx(sim.t) and sim.last_contact_ns == sim.t_ns
    assert sim.last_contact_wall == 'ceiling'
    t_touch = sim.t
    for _ in range(8):
        sim.step([-1.0])
    assert sim.state[0] < m.h_max - 0.05 and sim.state[1] < 0      # reverse thrust pulls it away
    assert not sim.last_step_touched and sim.last_contact_time <= t_touch + 2 * m.dt


def test_floor_stops_a_descent():
    m = BlimpHeave.realistic(L0=0.0, tau_m=0.0)
    s = np.array([-1.0, -0.5])
    s, touched = m.step_with_contact(s, -1.0, noise_free=True)
    assert touched and s.tolist() == [-1.1, 0.0]
    s, touched = m.step_with_contact(s, -1.0, noise_free=True)   # still pushed down: stays, touching
    assert touched and s.tolist() == [-1.1, 0.0]
    s, touched = m.step_with_contact(s, 0.5, noise_free=True)    # pulled up: leaves, no contact
    assert not touched and s[0] > -1.1 and s[1] > 0


def test_paper_preset_has_no_walls():
    m = BlimpHeave.paper()
    s = np.array([0.0, 0.0])
    for _ in range(20):
        s, touched = m.step_with_contact(s, 1.0, noise_free=True)
        assert not touched
    assert s[0] > 1.1 + 1.0
    sim = Simulation(m, [0.0, 0.0], 0, CommandHold([0.0], 1.0))
    for _ in range(20):
        sim.step([-1.0])
    assert sim.state[0] < -1.1 - 1.0 and sim.contacts == 0 and sim.last_contact_time is None


def test_noise_never_pushes_the_true_state_through_a_wall():
    m = BlimpHeave.realistic(process_noise_std=[0.05, 0.05], sensor_noise_std=[0.05, 0.05])
    sim = Simulation(m, [0.0, 0.0], 3, CommandHold([0.0], 1.0))
    seen, walls = [], set()
    for k in range(400):
        sim.step([1.0 if (k // 40) % 2 == 0 else -1.0])   # 10 s up, 10 s down, ...
        assert m.h_min <= sim.state[0] <= m.h_max
        seen.append(sim.observed[0])
        if sim.last_step_touched:
            walls.add(sim.last_contact_wall)
    assert sim.contacts > 40 and walls == {'floor', 'ceiling'}
    assert max(seen) > m.h_max or min(seen) < m.h_min   # the sensor noise is on the reading only
    # A batch of states on and near the ceiling, noise pushing them up: none passes it.
    rng = np.random.default_rng(0)
    S = np.column_stack([np.full(500, 1.095), np.full(500, 0.02), np.full(500, m.k_T)])
    nxt, touched = m.step_with_contact(S, np.ones(500), rng=rng)
    assert touched.shape == (500,) and touched.all()
    assert np.all(nxt[:, 0] <= m.h_max) and np.all(nxt[:, 0] >= m.h_min)


def test_noise_on_the_wall_is_stopped_even_from_a_free_step():
    # One step that ends inside the room, then process noise that would carry it past the ceiling.
    m = BlimpHeave.realistic(tau_m=0.0, process_noise_std=[1.0, 0.0])
    free, touched = m.step_with_contact([1.0, 0.0], 0.0, noise_free=True)
    assert not touched and free[0] < m.h_max
    hits = 0
    for seed in range(20):
        nxt, touched = m.step_with_contact([1.0, 0.0], 0.0, rng=np.random.default_rng(seed))
        assert m.h_min <= nxt[0] <= m.h_max
        assert touched == (nxt[0] in (m.h_min, m.h_max))
        hits += touched
    assert 0 < hits < 20


def test_step_is_still_a_pure_map():
    m = BlimpHeave.realistic()
    s = m.full_state([1.05, 0.4], 1.0)
    first = m.step(s, 1.0)
    assert np.array_equal(first, m.step(s, 1.0)) and np.array_equal(s, m.full_state([1.05, 0.4], 1.0))
    assert first[0] == m.h_max
    with_contact, touched = m.step_with_contact(s, 1.0)
    assert touched and np.array_equal(with_contact, first)
    a, b = (m.step(s, 1.0, rng=np.random.default_rng(7)) for _ in range(2))
    assert np.array_equal(a, b)
    # The walls draw no random numbers: a run's noise sequence is the one without walls.
    r1, r2 = np.random.default_rng(1), np.random.default_rng(1)
    m.step(s, 1.0, rng=r1)
    BlimpHeave.realistic(h_min=None, h_max=None).step(s, 1.0, rng=r2)
    assert r1.standard_normal() == r2.standard_normal()


def test_far_from_the_walls_they_change_nothing():
    walled, free = BlimpHeave.realistic(), BlimpHeave.realistic(h_min=-math.inf, h_max=math.inf)
    s = walled.full_state([0.0, 0.1], 0.3)
    for _ in range(8):
        a, b = walled.step(s, 0.3, noise_free=True), free.step(s, 0.3, noise_free=True)
        assert np.array_equal(a, b)
        s = a


def test_batch_contacts_row_by_row():
    m = BlimpHeave.realistic()
    S = np.array([[0.0, 0.0, 0.0], [1.08, 0.3, 0.3], [-1.08, -0.3, -0.18], [1.1, 0.0, -0.18]])
    A = np.array([0.0, 1.0, -1.0, -1.0])
    nxt, touched = m.step_with_contact(S, A, noise_free=True)
    assert touched.tolist() == [False, True, True, False]
    for i in range(len(S)):
        row, hit = m.step_with_contact(S[i], A[i], noise_free=True)
        assert hit == touched[i] and np.array_equal(row, nxt[i])


def test_wall_parameters_from_yaml_style_values():
    assert BlimpHeave.realistic(h_min=None, h_max=None).walls is None
    assert BlimpHeave.realistic(h_min=float('-inf'), h_max=float('inf')).walls is None
    m = make_model({'model': 'blimp', 'preset': 'paper', 'h_min': -6, 'h_max': None})
    assert m.walls == (0, 1, -6.0, math.inf)
    assert BlimpHeave(**m.params).params == m.params


@pytest.mark.parametrize('params, name, text', [
    ({'h_min': 1.1}, 'h_min', 'h_max'),
    ({'h_min': 0.5, 'h_max': 0.5}, 'h_min', 'h_max'),
    ({'h_min': math.nan}, 'h_min', 'None'),
    ({'h_max': -math.inf}, 'h_max', 'None'),
    ({'h_min': math.inf}, 'h_min', 'None'),
    ({'h_max': 'ceiling'}, 'h_max', 'number'),
    ({'h_max': 0.9}, 'box_high', 'h_max'),
    ({'h_min': -0.9}, 'box_low', 'h_min'),
    ({'box_high': [1.2, 0.6, 1.0]}, 'box_high', 'h_max'),
])
def test_bad_walls_name_the_parameter(params, name, text):
    with pytest.raises(ModelError, match=f"parameter '{name}'") as err:
        BlimpHeave.realistic(**params)
    assert text in str(err.value)


def test_simulation_starts_an_initial_height_beyond_a_wall_on_it_and_clamps_on_new_walls():
    sim = Simulation(BlimpHeave.realistic(), [1.5, 0.3], 0, CommandHold([0.0], 1.0))
    assert sim.state.tolist() == [1.1, 0.0, 0.0] and sim.contacts == 0
    assert Simulation(BlimpHeave.realistic(), [-1e6, -0.3], 0, CommandHold([0.0], 1.0)).state[0] == -1.1
    sim = Simulation(BlimpHeave.paper(), [7.0, 0.5], 0, CommandHold([0.0], 1.0))
    sim.replace_model(BlimpHeave.paper(h_max=6.0))
    assert sim.state.tolist() == [6.0, 0.0] and sim.contacts == 0


def test_transitions_with_contact_marks_the_box_rows_that_reach_a_wall():
    m = BlimpHeave.realistic()
    X = np.array([[0.0, 0.0, 0.0], [1.0, 0.6, 1.0], [-1.0, -0.6, -1.0], [1.0, -0.6, 1.0]])
    S1, touched = m.transitions_with_contact(X, noise_free=True)
    assert touched.tolist() == [False, True, True, False]
    np.testing.assert_array_equal(S1, m.transitions(X, noise_free=True))
    assert S1[1].tolist() == [1.1, 0.0] and S1[2].tolist() == [-1.1, 0.0]


def test_a_wall_contact_is_counted_by_the_sim_the_pairer_and_the_bag(graph, tmp_path):
    from pathlib import Path

    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    from blimp_learning.bag.reader import open_bag, read_run
    from blimp_learning.contract import CONTACT
    from blimp_learning.ros import msgs
    from blimp_learning.ros.learner_node import LearnerNode
    from blimp_learning.ros.parameters import STATE_QOS
    from blimp_learning.ros.recorder_node import RecorderNode
    from blimp_learning.ros.sim_node import BlimpSimNode, parameter_overrides_from_yaml

    config = Path(__file__).resolve().parents[1] / 'config'

    def params(name, file, **extra):
        base = parameter_overrides_from_yaml(str(config / file), name)
        return [p for p in base if p.name not in extra] + [Parameter(k, value=v) for k, v in extra.items()]

    sim = graph.add(BlimpSimNode(context=graph.context, parameter_overrides=params(
        'blimp_sim_node', 'sim.yaml', publish_clock=True, lockstep=True, lockstep_timeout=0.0,
        real_time_factor=0.0, initial_state=[0.8, 0.3], wait_for_subscribers=3)))
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=params(
        'blimp_learner_node', 'learner.yaml', use_sim_time=True, inline_cycle=True)))
    recorder = graph.add(RecorderNode(context=graph.context, parameter_overrides=params(
        'blimp_recorder_node', 'recorder.yaml', output_dir=str(tmp_path / 'bag'), use_sim_time=True)))
    pilot = graph.add(Node('pilot', context=graph.context))
    cmd = pilot.create_publisher(Float64MultiArray, 'blimp/motor_cmd', STATE_QOS)
    seen = []

    def on_state(msg):   # full thrust up into the ceiling for 10 s, then down and away
        seen.append(msg)
        cmd.publish(msgs.command_to_msg([1.0 if len(seen) <= 40 else -1.0]))
    pilot.create_subscription(msgs.Odometry, 'blimp/state', on_state, STATE_QOS)
    assert graph.spin_until(lambda: sim.sim.t >= 16.0, timeout=120)
    recorder.close_bag()
    contacts = sim.sim.contacts
    assert contacts > 10 and max(m.pose.pose.position.z for m in seen) < 1.15   # stopped at 1.1 m (+ noise)
    assert sim.stats['wall_contacts'] == contacts
    # Each period that touched closes a transition the pairer refuses (the first, from the
    # state before the learner had any command, may not).
    assert contacts - 1 <= learner.pairer.rejected['wall_contact'] <= contacts
    bag = open_bag(tmp_path / 'bag')
    assert bag.topics[CONTACT].count == contacts
    statuses = [v for v in read_run(bag).diagnostics.values if 'wall_contacts' in v]
    assert statuses and int(statuses[-1]['wall_contacts']) >= contacts - 1
