"""One declaration per parameter: the shipped YAML agrees with the dataclasses, and the shared rules.

Every value a shipped params file sets that the code also defaults (every one: a key the node does
not declare is an error) equals the dataclass default, or the difference is listed below with its
reason. The sim's physics default to its ``preset``'s values, so they are compared with the preset
the file names.
"""
import math
import re
from pathlib import Path

import pytest

from blimp_learning.bag.settings import EvalError, controller_settings, load_settings, sim_model_from_yaml
from blimp_learning.online.config import LearnerConfig, LearnerNodeConfig
from blimp_learning.params import nodes, params_file
from blimp_learning.params.build import ConfigError, build_config, config_values, config_warnings
from blimp_learning.params.rules import MAX_PERIOD, is_timer_period
from blimp_learning.params.sim import NOT_PHYSICS, SimConfig
from blimp_sim.heave import BlimpHeave

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / 'config').glob('*.yaml')) + sorted((ROOT / 'config' / 'paper').glob('*.yaml'))
PAPER_BLIMP = "the paper's simulated blimp (F_m = 10 N on 1 kg, dt 0.2 s, box h in [-5, 5] m)"
#: (file relative to config/, parameter) -> why the shipped value is not the dataclass default.
DELIBERATE = {
    **{('paper/learner.yaml', name): PAPER_BLIMP for name in ('dt', 'x_lo', 'x_hi', 'prior_A', 'prior_B')},
    ('paper/learner.yaml', 'refit_every'): "the paper's cadence: a refit every 4 new points",
    ('paper/learner.yaml', 'viable_targets'): 'the paper asks for any state-action of its box (no walls)',
    **{('paper/controller.yaml', name): PAPER_BLIMP
       for name in ('x_lo', 'x_hi', 'dt', 'runup.nominal_authority')},
    ('paper/controller.yaml', 'R'): 'R 1 left the box with 383 of 600 transitions in 120 s, R 10 with 205',
    ('paper/controller.yaml', 'tolerance'): "the paper box's scale: 5x the realistic h tolerance",
    ('paper/controller.yaml', 'mpc.motor_lag'): "the paper's simulated blimp has no motor lag (tau_m 0)",
    **{('paper/sim.yaml', name): 'a simulation experiment: lockstep as fast as the loop answers, on /clock'
       for name in ('publish_clock', 'real_time_factor', 'lockstep', 'wait_for_subscribers')},
}


def _node(path: Path) -> str:
    return next(iter(params_file.load(path))).rsplit('/', 1)[-1]


@pytest.mark.parametrize('path', FILES, ids=[str(p.relative_to(ROOT / 'config')) for p in FILES])
def test_every_shipped_value_is_the_dataclass_default_or_a_listed_difference(path):
    node = _node(path)
    values = params_file.node_parameters(path, node)
    preset = {'preset': values['preset']} if 'preset' in values else {}
    defaults = config_values(build_config(nodes.config_class(node), preset))
    rel = str(path.relative_to(ROOT / 'config'))
    assert set(values) <= set(defaults), set(values) - set(defaults)
    differ = {name for name, value in values.items() if value != defaults[name]}
    listed = {name for (file, name) in DELIBERATE if file == rel}
    assert differ == listed, {name: (values[name], defaults[name]) for name in differ ^ listed}


@pytest.mark.parametrize('path', FILES, ids=[str(p.relative_to(ROOT / 'config')) for p in FILES])
def test_the_shipped_files_pass_the_check_and_validate_without_warnings(path):
    warned = []
    nodes.node_config(path, _node(path), warn=warned.append)
    assert warned == []


def test_the_sims_physics_parameters_are_the_presets_keys():
    # A physics parameter added to the presets needs its field (None: the preset's value).
    for preset in BlimpHeave.PRESETS.values():
        assert set(SimConfig.physics_names()) == set(preset) - set(NOT_PHYSICS)
    resolved = build_config(SimConfig, {'preset': 'paper', 'k_T': 5.0})
    assert resolved.k_T == 5.0 and resolved.m == 1.0 and resolved.dt == 0.2
    assert resolved.model().params == BlimpHeave.paper(k_T=5.0).params


def test_learner_defaults_are_the_shipped_learners():
    # Code that builds a LearnerConfig() flies the learner the nodes fly (noise_floor, length_floor).
    shipped = load_settings(ROOT / 'config' / 'learner.yaml').learner
    assert LearnerConfig() == shipped
    assert LearnerNodeConfig().learner_settings() == shipped


def test_offline_readers_build_through_the_one_function(tmp_path):
    path = tmp_path / 'c.yaml'
    path.write_text('/**/blimp_controller_node:\n  ros__parameters:\n    max_actve: 3\n')
    with pytest.raises(EvalError, match=r'c.yaml:3: max_actve: not a parameter of blimp_controller_node'):
        controller_settings(path)
    path.write_text('/**/blimp_sim_node:\n  ros__parameters:\n    preset: paper\n    k_T: 5.0\n')
    assert sim_model_from_yaml(path).params == BlimpHeave.paper(k_T=5.0).params


@pytest.mark.parametrize('value, ok', [(1.0, True), (1e-9, True), (MAX_PERIOD, True), (0.0, False),
                                       (-1.0, False), (math.inf, False), (math.nan, False),
                                       (1e12, False), (MAX_PERIOD + 1, False), (1e-12, False)])
def test_one_rule_for_every_timer_period(value, ok):
    assert is_timer_period(value) is ok
    assert is_timer_period(value, off=True) is (ok or value == 0.0)


TIMER_PERIODS = [('blimp_learner_node', 'retrain_period', False),
                 ('blimp_learner_node', 'source_check_period', True),
                 ('blimp_controller_node', 'diagnostics_period', False),
                 ('blimp_controller_node', 'source_check_period', True),
                 ('blimp_recorder_node', 'flush_period', True),
                 ('blimp_recorder_node', 'source_check_period', True),
                 ('blimp_sim_node', 'source_check_period', True),
                 ('blimp_sim_node', 'dt', False)]


@pytest.mark.parametrize('node, name, off', TIMER_PERIODS)
@pytest.mark.parametrize('value', [math.inf, 1e12, -1.0, 1e-12, 0.0])
def test_every_period_that_becomes_a_timer_is_refused_naming_it(node, name, off, value):
    if off and value == 0.0:
        build_config(nodes.config_class(node), {name: value})
        return
    with pytest.raises((ConfigError, ValueError), match=rf'^parameter \'?{name}\'?: '):
        build_config(nodes.config_class(node), {name: value})


def test_the_sims_step_timer_is_dt_over_the_real_time_factor():
    with pytest.raises(ConfigError, match=r"^parameter real_time_factor: dt / real_time_factor is the step"):
        build_config(SimConfig, {'real_time_factor': 1e-12})
    assert build_config(SimConfig, {'real_time_factor': math.inf}).step_period() == 0.0


@pytest.mark.parametrize('changes, message', [
    ({'x_hi': [1e308, 0.6, 1.0]}, 'parameter x_hi: x_hi - x_lo must be at most 1e+150'),
    ({'x_lo': [-1e308, -0.6, -1.0], 'x_hi': [1e308, 0.6, 1.0]}, 'parameter x_hi: x_hi - x_lo'),
    ({'n_candidates': 1},
     'parameter n_candidates: rule paper picks 2 per round (targets_per_cycle 1 x 2 outputs): needs at'),
    ({'n_candidates': 3, 'targets_per_cycle': 2}, 'picks 4 per round (targets_per_cycle 2 x 2 outputs)'),
    ({'n_candidates': 1, 'rule': 'alc'}, '(targets_per_cycle 1) besides its reference set: needs at least 2'),
    ({'n_candidates': 4, 'rule': 'mi', 'targets_per_cycle': 3}, 'reference set: needs at least 5'),
    ({'n_candidates': 2, 'rule': 'joint', 'targets_per_cycle': 3}, 'rule joint picks 3 per round'),
    ({'n_candidates': 10 ** 6}, 'parameter n_candidates: must be at most 100000'),
    ({'seed': 1.5}, 'parameter seed: expected an integer, got 1.5'),
    ({'buffer_size': 1e308}, 'parameter buffer_size: expected an integer, got 1e+308'),
])
def test_learner_settings_it_cannot_learn_with_are_refused(changes, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        build_config(LearnerNodeConfig, changes)


@pytest.mark.parametrize('rule, k, needed', [('paper', 1, 2), ('paper', 3, 6), ('alc', 1, 2), ('mi', 3, 5),
                                             ('default', 2, 3), ('joint', 3, 3), ('flight', 1, 1)])
def test_the_fewest_candidates_of_a_rule_are_enough_for_a_selection(rule, k, needed):
    import numpy as np

    from blimp_learning.online.learner import OnlineLearner
    from blimp_learning.online.reports import CycleReport
    from blimp_learning.online.targets import select_targets
    config = build_config(LearnerNodeConfig, {'rule': rule, 'targets_per_cycle': k, 'n_candidates': needed,
                                              'viable_targets': False})   # every candidate is scored
    with pytest.raises(ConfigError):
        build_config(LearnerNodeConfig, {'rule': rule, 'targets_per_cycle': k, 'n_candidates': needed - 1})
    learner = OnlineLearner(config.learner_settings())
    rng = np.random.default_rng(0)
    X = learner.lo + rng.random((8, 3)) * (learner.hi - learner.lo)
    model = learner.new_model().fit(X[:, :2], X[:, 2:], X[:, :2] * 0.9)
    targets, _ = select_targets(model.gp, model.predict, config, rng, learner.lo, learner.hi, lambda x: x,
                                X[0, :2],
                                CycleReport(t=0.0, active_set_size=8))
    assert len(targets) == config.picks_per_round() if rule != 'flight' else len(targets) == 1


def test_a_dt_the_nominal_model_was_not_made_for_is_a_warning_naming_the_parameters():
    assert config_warnings(build_config(LearnerNodeConfig, {})) == []
    warned = config_warnings(build_config(LearnerNodeConfig, {'dt': 0.2}))
    assert len(warned) == 1 and warned[0].startswith('parameters prior_A, prior_B: the nominal model is of')
    assert 'parameter dt (0.2 s)' in warned[0]
    fixed = {'dt': 0.2, 'prior_A': [1.0, 0.2, 0.0, 1.0], 'prior_B': [0.2, 2.0]}
    assert config_warnings(build_config(LearnerNodeConfig, fixed)) == []
    only_b = config_warnings(build_config(LearnerNodeConfig, {**fixed, 'prior_B': [0.0049, 0.04]}))
    assert len(only_b) == 1 and only_b[0].startswith('parameter prior_B: ')


def test_a_motor_lag_of_several_periods_is_a_warning_naming_tau_m_and_previous_action():
    assert config_warnings(build_config(SimConfig, {})) == []
    warned = config_warnings(build_config(SimConfig, {'tau_m': 2.0}))
    assert len(warned) == 1 and warned[0].startswith('parameter tau_m: ') and 'previous_action' in warned[0]


@pytest.mark.parametrize('cls, values, message', [
    (nodes.config_class('blimp_controller_node'), {'Q': [math.nan, 1.0]},
     r'parameter Q must be finite, got \[\[nan, 0.0\], \[0.0, 1.0\]\]'),
    (SimConfig, {'seed': 1.5}, 'parameter seed: expected an integer, got 1.5'),
    (nodes.config_class('blimp_recorder_node'), {'topics': None}, 'parameter topics: must name at least one'),
    (nodes.config_class('blimp_recorder_node'), {'topics': []}, 'parameter topics: must name at least one'),
])
def test_messages_say_what_is_wrong_with_the_value(cls, values, message):
    with pytest.raises(ConfigError, match=f'^{message}'):
        build_config(cls, values)


def test_the_fewest_candidates_are_the_fewest_select_can_pick_from():
    from blimp_learning.active.select import DEFAULT_REF_SIZE, candidates_needed, reference_size
    for k in (1, 2, 5, DEFAULT_REF_SIZE - 1, DEFAULT_REF_SIZE, DEFAULT_REF_SIZE + 1, 450):
        n = candidates_needed('alc', k)
        assert n - reference_size(n) >= k > (n - 1) - reference_size(n - 1)
        assert candidates_needed('paper', k) == candidates_needed('random', k) == k


def test_a_learner_and_controller_of_one_loop_with_other_nominal_models_are_a_warning():
    for folder in (ROOT / 'config', ROOT / 'config' / 'paper'):
        learner = nodes.node_config(folder / 'learner.yaml', 'blimp_learner_node')
        controller = nodes.node_config(folder / 'controller.yaml', 'blimp_controller_node')
        assert nodes.loop_warnings(learner, controller) == []
    dt_02 = {'dt': 0.2, 'prior_A': [1.0, 0.2, 0.0, 1.0], 'prior_B': [0.0031, 0.031]}
    controller = nodes.node_config(None, 'blimp_controller_node')
    warned = nodes.loop_warnings(build_config(LearnerNodeConfig, dt_02), controller)
    assert len(warned) == 1 and warned[0].startswith('parameter runup.nominal_authority: 0.04, but the')
