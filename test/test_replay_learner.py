"""Replaying a shipped sample bag into a fresh learner node reproduces the recorded run.

The real blimp_learner_node (use_sim_time, inline cycle, the run's config, rule and seed) gets
the bag's /blimp/state, /blimp/motor_cmd and /clock over DDS from a lockstep BagPlayer, in
recording order, so its timer fires at the recorded /clock. Everything it publishes is
compared with what the bag recorded from the original learner: every target (stamp,
model_seq, s*, a*), every linearisation [A | B | f*] (the final model's predictive mean and
slopes at its targets), and every /diagnostics status (transitions observed, active-set size,
NLL of the final model). Nothing here is taken from a particular run: when the learner
changes, `make samples` re-records the bags and this test follows them.
"""
import re
from pathlib import Path

import numpy as np
import pytest

from blimp_learning.bag.reader import open_bag, read_run
from blimp_learning.contract import CLOCK, COMMAND, CONTACT, STATE

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / 'bags' / 'samples'
CONFIG = ROOT / 'config'
LEARNER_STATUS = 'blimp_learning/learner'


def sample_runs() -> dict:
    """name -> {'rule', 'seed', 'duration'} of each `blimp demo` line of the Makefile's samples target."""
    text = (ROOT / 'Makefile').read_text()
    recipe = re.search(r'^samples:.*?\n((?:\t.*\n?)+)', text, re.M)
    assert recipe, 'Makefile has no samples target'
    runs = {}
    for line in recipe.group(1).splitlines():
        if 'blimp demo' not in line:
            continue
        opts = dict(re.findall(r'--(\w+) (\S+)', line))
        runs[Path(opts['output']).name] = {'rule': opts.get('rule', 'default'),
                                           'seed': int(opts.get('seed', 0)),
                                           'duration': float(opts['duration'])}
    return runs


def sample(name: str) -> Path:
    path = SAMPLES / name
    if not (path / 'metadata.yaml').is_file():
        pytest.fail(f'{path} is missing: run `make samples`')
    return path


def learner_node(context, rule: str, seed: int):
    """The learner as `blimp demo` configures it (config/learner.yaml, sim time, inline cycle)."""
    from rclpy.parameter import Parameter

    from blimp_learning.ros.learner_node import LearnerNode
    from blimp_learning.ros.sim_node import parameter_overrides_from_yaml
    params = parameter_overrides_from_yaml(str(CONFIG / 'learner.yaml'), 'blimp_learner_node')
    params += [Parameter('use_sim_time', value=True), Parameter('inline_cycle', value=True),
               Parameter('seed', value=seed), Parameter('rule', value=rule)]
    return LearnerNode(context=context, parameter_overrides=params)


def learner_outputs(graph):
    """A node collecting the learner's targets, Jacobians and statuses, with its clock."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64MultiArray
    node = graph.add(Node('eavesdropper', context=graph.context))
    latched = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    got = {'target': [], 'jacobians': [], 'status': []}
    node.create_subscription(Float64MultiArray, '/blimp/learner/target',
                             lambda m: got['target'].append(np.asarray(m.data)), latched)
    node.create_subscription(Float64MultiArray, '/blimp/learner/jacobians',
                             lambda m: got['jacobians'].append(np.asarray(m.data)), latched)

    def on_diag(m):
        for st in m.status:
            if st.name == LEARNER_STATUS:
                got['status'].append({kv.key: kv.value for kv in st.values})
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 100)
    return got


def recorded_statuses(run):
    d = run.diagnostics
    return [v for name, v in zip(d.name, d.values, strict=True) if name == LEARNER_STATUS]


@pytest.mark.parametrize('name', sorted(sample_runs())[:1])
def test_replayed_bag_reproduces_the_recorded_learner(graph, name):
    from rclpy.node import Node

    from blimp_learning.ros.replay import BagPlayer, spin_until_idle
    settings = sample_runs()[name]
    bag = open_bag(sample(name))
    run = read_run(bag)
    assert bag.recovery is None and len(run.targets.t) > 0
    learner = graph.add(learner_node(graph.context, settings['rule'], settings['seed']))
    got = learner_outputs(graph)
    player = BagPlayer(graph.add(Node('player', context=graph.context)), bag,
                       topics=[CONTACT, STATE, COMMAND, CLOCK], clock=False,
                       spin=lambda: spin_until_idle(graph.executor))
    assert player.wait_for_subscribers(10.0, [CONTACT, STATE, COMMAND]) == []
    assert player.play() == sum(bag.topics[t].count for t in (CONTACT, STATE, COMMAND, CLOCK))
    spin_until_idle(graph.executor)

    # The same inputs at the same cycles: per cycle, as many transitions and the same active set.
    recorded = recorded_statuses(run)
    assert len(got['status']) == len(recorded) == learner.cycles
    for mine, theirs in zip(got['status'], recorded, strict=True):
        for key in ('transitions', 'transitions_accepted', 'active_set_size', 'model_seq',
                    'reached', 'abandoned'):
            assert mine.get(key) == theirs.get(key), key
    assert len(learner.learner.active) == int(recorded[-1]['active_set_size']) > 0

    # The same targets, published at the same sim time with the same model_seq.
    targets = np.array(got['target'])
    expected = np.column_stack([run.targets.stamp, run.targets.model_seq, run.targets.s_star,
                                run.targets.a_star])
    assert targets.shape[0] == expected.shape[0]
    stamps = targets[:, 0] + targets[:, 1] * 1e-9
    np.testing.assert_allclose(stamps, expected[:, 0], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(targets[:, 2], expected[:, 1])
    np.testing.assert_allclose(targets[:, 3:], expected[:, 2:], rtol=0, atol=1e-9)

    # The same model: its mean and slopes at every target, and its marginal likelihood.
    jac = np.array(got['jacobians'])
    rec = run.jacobians
    assert jac.shape[0] == len(rec.t)
    n = rec.A.shape[1]
    M = jac[:, 6:].reshape(len(jac), n, -1)   # with the action's ends: [A | B | f* | s'(a_min) | s'(a_max)]
    np.testing.assert_array_equal(jac[:, 2], rec.model_seq)
    np.testing.assert_allclose(M[:, :, n + 1], rec.f, rtol=0, atol=1e-6)
    np.testing.assert_allclose(M[:, :, :n], rec.A, rtol=0, atol=1e-5)
    np.testing.assert_allclose(M[:, :, n:n + 1], rec.B, rtol=0, atol=1e-5)
    np.testing.assert_allclose(M[:, :, n + 2:].transpose(0, 2, 1), rec.f_ends, rtol=0, atol=1e-6)
    np.testing.assert_allclose(jac[:, 4:6], rec.braking, rtol=0, atol=1e-6)
    nll_mine = [float(s['nll']) for s in got['status']]
    nll_rec = [float(s['nll']) for s in recorded]
    np.testing.assert_allclose(nll_mine, nll_rec, rtol=1e-6, atol=1e-6, equal_nan=True)
    assert np.isfinite(nll_rec).any()   # the model was fitted at least once

    # The active set: transitions of the bag (consecutive recorded states, the command between).
    st, cmd = run.states, run.commands
    for tr in learner.learner.active:
        k = int(np.flatnonzero(np.isclose(st.stamp, tr.t, rtol=0, atol=1e-9))[0])
        np.testing.assert_array_equal(tr.s, st.s[k])
        np.testing.assert_array_equal(tr.s_next, st.s[k + 1])
        held = cmd.a[(cmd.t >= st.t[k]) & (cmd.t <= st.t[k + 1])]
        assert any(np.array_equal(tr.a, a) for a in held)

    # The offline re-run of `blimp eval` (numpy, no DDS) ends with the same active set and params.
    from blimp_learning.bag import rerun
    from blimp_learning.bag.settings import load_settings
    settings = load_settings(CONFIG / 'learner.yaml', rule=settings['rule'], seed=settings['seed'])
    rep = rerun.rerun(rerun.rebuild_transitions(bag, run, settings), rerun.recorded_cycles(bag),
                      settings, run, curve=False)
    assert rep.complete
    offline = rep.learner
    assert [tr.t for tr in offline.active] == [tr.t for tr in learner.learner.active]
    mine, theirs = learner.learner.model.gp.params, offline.model.gp.params
    assert sorted(mine) == sorted(theirs)
    for key in mine:
        np.testing.assert_allclose(mine[key], theirs[key], rtol=1e-6, atol=1e-9, err_msg=key)
