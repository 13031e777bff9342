"""The realistic blimp's effects (lag, asymmetry, leak, walk) through the loop, and their limits.

Each effect alone runs the numpy closed loop; the whole preset runs `blimp demo`, `blimp eval` of
its bag and `blimp experiment online --quick`; the held-out reference is checked against closed
forms; a bad value of each effect parameter stops the sim node and `blimp demo` at start-up with
one line naming it.
"""
import csv
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from config_copy import edited_config
from rclpy.parameter import Parameter

from blimp_learning.apps.cli import main as blimp
from blimp_learning.control.config import ControllerConfig
from blimp_learning.evaluation.loop import ClosedLoop, held_out_set, rmse
from blimp_learning.online.config import LearnerConfig
from blimp_learning.ros.sim_node import BlimpSimNode, SimConfigError
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

ROOT = Path(__file__).resolve().parents[1]
NO_EFFECTS = {'reverse_thrust_ratio': 1.0, 'tau_m': 0.0, 'L0_rate': 0.0, 'L0_walk': 0.0}
#: One effect each; the drifts 100x the preset's so that 30 s of flight moves L0 by ~0.01 N.
EFFECTS = {'lag': {'tau_m': 0.1}, 'asymmetry': {'reverse_thrust_ratio': 0.6},
           'leak': {'L0_rate': -3.8e-4}, 'walk': {'L0_walk': 3.2e-3}}
BAD_VALUES = [('tau_m', -0.1), ('tau_m', 0.001), ('reverse_thrust_ratio', -0.6),
              ('L0_rate', float('nan')), ('L0_walk', -3.2e-4)]
DURATION = 30.0


def closed_loop(model, seed=1):
    """The numpy loop over ``model``, tracked by the LQR (the effects' subject is the sim and the learner)."""
    sim = Simulation(model, [0.0, 0.0], seed, CommandHold([0.0], 1.0))
    config = LearnerConfig(seed=seed, noise_floor=0.01, n_candidates=300)
    return ClosedLoop(sim, config, ControllerConfig(controller='lqr'))


@pytest.mark.parametrize('effect', EFFECTS)
def test_each_effect_runs_through_the_closed_loop_and_the_learner_stays_finite(effect):
    model = BlimpHeave.realistic(**{**NO_EFFECTS, **EFFECTS[effect]})
    loop = closed_loop(model)
    lag_gap = []
    for _ in range(int(DURATION / model.dt)):
        loop.step()
        if model.lag:
            lag_gap.append(abs(loop.sim.state[2] - model.thrust(loop.sim.last_action[0])))
    commands = np.array(loop.record.commands)
    assert len(commands) == DURATION / model.dt
    assert np.all(np.isfinite(commands)) and np.all(np.abs(commands) <= 1.0)
    assert loop.learner.fitted
    err = rmse(loop.learner.model, *held_out_set(loop.sim.model, 200, seed=5))   # lift of now
    assert np.all(np.isfinite(err)), err
    # The effect was there.
    if effect == 'lag':
        assert loop.sim.state.shape == (3,) and max(lag_gap) > 0.01       # N: thrust behind the command
    elif effect == 'asymmetry':
        assert np.any(commands < 0)                                       # reverse thrust was used
    elif effect == 'leak':
        assert loop.sim.model.L0 == pytest.approx(0.02 - 3.8e-4 * DURATION, abs=1e-12)
    else:
        assert 0 < abs(loop.sim.model.L0 - 0.02) < 5 * 3.2e-3 * math.sqrt(DURATION)


def test_the_realistic_preset_runs_through_the_closed_loop():
    loop = closed_loop(BlimpHeave.realistic(), seed=2)
    loop.run(DURATION)
    assert loop.learner.fitted and loop.learner.counts['reached'] >= 1
    assert np.all(np.isfinite(rmse(loop.learner.model, *held_out_set(loop.sim.model, 200, seed=5))))


def _ballistic(model, X, L0):
    """s' of a constant force over dt: no drag, the thrust already at its steady value for a."""
    h, v, a = X.T
    F = L0 + model.k_T * a * np.where(a >= 0, 1.0, 0.6)
    acc, dt = F / model.m_eff, model.dt
    return np.column_stack([h + v * dt + 0.5 * acc * dt * dt, v + acc * dt])


def test_held_out_reference_with_lag_is_the_settled_motor_at_the_given_lift():
    model = BlimpHeave.realistic(c1=0.0, c2=0.0)          # lag 0.1 s, reverse ratio 0.6
    X, S1 = held_out_set(model, 100, seed=4)
    X2, S2 = held_out_set(model, 100, seed=4)
    np.testing.assert_array_equal(X, X2)
    np.testing.assert_array_equal(S1, S2)                 # deterministic for a seed
    assert S1.shape == (100, 2) and np.any(X[:, 2] < 0)
    np.testing.assert_allclose(S1, _ballistic(model, X, 0.02), rtol=0, atol=1e-12)
    _, S_low = held_out_set(model, 100, seed=4, L0=-0.03)
    np.testing.assert_allclose(S_low, _ballistic(model, X, -0.03), rtol=0, atol=1e-12)
    assert model.L0 == 0.02                                # the model itself is untouched
    for _ in range(40):                                    # a leaking sim: its current lift
        model.advance_drift()
    _, S_now = held_out_set(model, 100, seed=4)
    np.testing.assert_allclose(S_now, _ballistic(model, X, 0.02 - 3.8e-6 * 40 * 0.25), rtol=0, atol=1e-12)


@pytest.mark.parametrize('name, value', BAD_VALUES)
def test_sim_node_refuses_a_bad_effect_value_in_one_line_naming_it(ros_context, name, value):
    with pytest.raises(SimConfigError) as err:
        BlimpSimNode(context=ros_context, start_timer=False,
                     parameter_overrides=[Parameter(name, value=value)])
    assert f"'{name}'" in str(err.value) and '\n' not in str(err.value)


def test_sim_entry_point_with_the_config_file_refuses_a_bad_tau_m():
    proc = subprocess.run([sys.executable, '-m', 'blimp_learning.ros.sim_node', '--ros-args', '--params-file',
                           str(ROOT / 'config/sim.yaml'), '-p', 'tau_m:=0.001'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and 'Traceback' not in proc.stderr
    assert [line for line in proc.stderr.splitlines() if 'tau_m' in line] == [
        "blimp_sim_node: parameter 'tau_m': must be 0 (no lag) or >= dt/substeps/2 = 0.0125 s "
        "(raise substeps for a faster motor), got 0.001"]


def _config_dir(tmp_path, **sim_changes):
    return edited_config(tmp_path, {'sim.yaml': sim_changes})


@pytest.mark.parametrize('name, value', BAD_VALUES)
def test_demo_refuses_a_bad_effect_value_in_one_line_naming_it(tmp_path, capfd, name, value):
    config = _config_dir(tmp_path, **{name: value})
    assert blimp(['demo', '--config-dir', str(config), '--no-record', '--duration', '5']) == 1
    err = capfd.readouterr().err
    assert 'Traceback' not in err
    lines = [line for line in err.splitlines() if line.startswith('blimp demo:')]
    assert len(lines) == 1 and f"parameter '{name}'" in lines[0], err


def test_demo_and_eval_run_the_realistic_preset(tmp_path, capfd):
    bag = tmp_path / 'bag'
    assert blimp(['demo', '--duration', '40', '--progress', '20', '--seed', '0', '--output', str(bag)]) == 0
    progress = re.findall(r'RMSE h (\S+) m \(\S+ nominal\)  ḣ (\S+) m/s', capfd.readouterr().err)
    assert len(progress) == 2 and np.all(np.isfinite(np.array(progress[-1], float))), progress
    assert blimp(['eval', str(bag), '--out', str(tmp_path)]) == 0
    out = capfd.readouterr()
    table = (out.out + out.err).split('exact hdot\n')[1].split('  (*')[0].splitlines()
    # t, points, transitions, next-60-s h and ḣ, sim h and ḣ, exact h and ḣ
    sim_errors = np.array([line.replace('*', '').split()[5:7] for line in table[1:]], float)
    assert len(sim_errors) >= 1 and np.all(np.isfinite(sim_errors)), table


def test_online_experiment_quick_runs_the_realistic_preset(tmp_path):
    out = tmp_path / 'online'
    assert blimp(['experiment', 'online', '--quick', '--rules', 'random', '--out', str(out)]) == 0
    rows = list(csv.reader((out / 'runs.csv').open()))[1:]
    assert rows
    for row in rows:
        numbers = [float(v) for v in row if _is_number(v)]
        assert numbers and np.all(np.isfinite(numbers)), row


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
