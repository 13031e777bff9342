"""A learner that cannot learn says so, and its active set holds each transition once (issue 27).

Repeated fit failures, repeated selection failures and a published model worse than the nominal
one on its own held-out check give a ``problem`` with the reason and the count (the node: ERROR on
its log and /diagnostics). The closest transition to a target may have been admitted for coverage
already: it is not admitted twice.
"""
import numpy as np
from test_faults_model import one_blas_thread  # noqa: F401 -- the same autouse fixture

import blimp_learning.online.learner as learner_module
from blimp_learning.apps.experiments.settings import flight_loop
from blimp_learning.online import active_set
from blimp_learning.online.health import REPEATED
from blimp_learning.online.reports import CycleReport, Publication
from blimp_learning.online.transitions import Transition


def test_the_active_set_never_holds_a_transition_twice():
    # retrain_period 0.1 (shorter than the 0.25 s period): a coverage pick of one cycle was the
    # closest transition to the target at the next, and the active set grew past the accepted ones.
    loop = flight_loop(0, {}, {'coverage_per_cycle': 2})
    loop.retrain_period = loop.next_cycle = 0.1
    learner = loop.learner
    for _ in range(15):   # 30 s: every transition is admitted until ~40 s, so a duplicate shows
        loop.run(2.0)
        ids, times = [id(tr) for tr in learner.active], [tr.t for tr in learner.active]
        assert len(set(ids)) == len(ids) and len(set(times)) == len(times)
        assert len(learner.active) <= learner.counts['transitions']
    assert learner.counts['reached'] + learner.counts['abandoned'] >= 2   # (before: a duplicate at 24 s)


def test_admitting_a_member_changes_nothing():
    lo, hi = np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0])
    trs = [Transition(float(k), np.array([0.1 * k, 0.0]), np.array([0.0]), np.zeros(2)) for k in range(3)]
    active = []
    assert [active_set.admit(active, tr, 2, lo, hi) for tr in trs] == ['added', 'added', 'replaced']
    assert active_set.admit(active, active[0], 2, lo, hi) == 'member' and len(active) == 2


def _grown(seconds=40.0):
    loop = flight_loop(1, {})
    loop.run(seconds)
    assert loop.learner.fitted
    return loop


def test_repeated_fit_failures_are_a_problem_with_the_reason_and_the_count(monkeypatch):
    loop = _grown()
    learner = loop.learner

    def broken(*args, **kwargs):
        raise FloatingPointError('injected')
    for method in ('condition', 'fit', 'add'):   # the class's: the learner restores a copy of its model
        monkeypatch.setattr(type(learner.model), method, broken)
    problems = []
    for _ in range(REPEATED + 1):
        loop.run(2.5)
        problems.append(loop.record.reports[-1].problem)
    assert problems[:REPEATED - 1] == [''] * (REPEATED - 1)
    assert problems[REPEATED - 1].startswith(f'the last {REPEATED} model updates failed (fit failed: inject')
    assert problems[REPEATED].startswith(f'the last {REPEATED + 1} model updates failed')
    monkeypatch.undo()
    loop.run(5.0)
    assert loop.record.reports[-1].problem == '' and learner.fitted


def test_repeated_selection_failures_are_a_problem_with_the_reason_and_the_count(monkeypatch):
    loop = _grown()

    def broken(*args, **kwargs):
        raise MemoryError('injected')
    monkeypatch.setattr(learner_module, 'select_targets', broken)
    loop.learner.target, loop.learner.queue = None, []
    for _ in range(REPEATED):
        loop.run(2.5)
    problem = loop.record.reports[-1].problem
    assert problem.startswith(f'the last {REPEATED} target selections failed (target selection failed: '
                              "MemoryError('injected')")


def test_a_model_worse_than_the_nominal_one_on_its_held_out_check_is_a_problem():
    # guard: false publishes the GP's residual unchecked: in this flight worse than the nominal
    # model from 10 s on (18 of 60 cycles to 150 s). With the guard it never is.
    loop = flight_loop(0, {}, {'guard': False})
    loop.run(30.0)
    worse = [r for r in loop.record.reports if r.problem]
    assert worse and worse[0].problem.startswith('the published model is worse than the nominal one on its '
                                                 'held-out check (RMSE per output')
    r = worse[0]
    assert any(p > n for p, n in zip(r.held_out_rmse, r.nominal_held_out_rmse, strict=True))
    guarded = flight_loop(0, {})
    guarded.run(60.0)
    checked = [r for r in guarded.record.reports if r.held_out_rmse]
    assert checked and not any(r.problem for r in guarded.record.reports)
    assert all(np.all(np.asarray(r.held_out_rmse) <= np.asarray(r.nominal_held_out_rmse) * (1 + 1e-9))
               for r in checked)


def test_the_node_says_it_cannot_learn_at_error_on_its_log_and_diagnostics(graph, capfd):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.node import Node

    from blimp_learning.ros.learner_node import LearnerNode
    learner = graph.add(LearnerNode(context=graph.context))
    probe = graph.add(Node('probe', context=graph.context))
    statuses = []
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.extend(m.status), 10)
    report = CycleReport(t=1.0, active_set_size=5, model_ok=False, reason='fit failed: x',
                         problem='the last 3 model updates failed (fit failed: x)')
    pub = Publication(1, np.zeros(2), np.zeros(1), np.eye(2), np.zeros((2, 1)), np.zeros(2))
    learner._publish(pub, report)
    assert graph.spin_until(lambda: statuses, 5.0)
    status = statuses[-1]
    assert status.level == DiagnosticStatus.ERROR
    assert status.message == 'cannot learn: the last 3 model updates failed (fit failed: x)'
    values = {kv.key: kv.value for kv in status.values}
    assert values['best_gain'] == '-'                 # never 'nan'
    err = capfd.readouterr().err
    assert '[ERROR]' in err and 'cannot learn: the last 3 model updates failed' in err


def test_the_first_fit_waits_until_every_input_varies_and_is_no_failure():
    # The first transitions of a flight may all carry one command (the safe command before any
    # model, or a saturated run-up): a GP cannot scale a constant input.
    from blimp_learning.online.config import LearnerConfig
    from blimp_learning.online.learner import OnlineLearner
    learner = OnlineLearner(LearnerConfig(coverage_per_cycle=4, n_initial=4))
    rng = np.random.default_rng(0)

    def flown(t, a):
        s = rng.uniform(-0.5, 0.5, 2)
        return Transition(t, s, np.array([a]), s + [0.25 * s[1], 0.01 * a])

    for k in range(6):
        learner.observe(flown(0.25 * k, 0.0))
    _, report = learner.cycle(2.5)
    assert not learner.fitted and report.model_ok and 'constant' in report.reason
    assert learner.counts['waiting_varied_inputs'] == 1 and learner.counts['fit_failed'] == 0
    assert learner.health.problem() == ''
    for t in (2.75, 3.0):                    # a wait that lasts: the learner says it cannot learn
        learner.observe(flown(t, 0.0))
        learner.cycle(t)
    assert 'constant in the active set' in learner.health.problem()
    for k in range(6):
        learner.observe(flown(2.5 + 0.25 * k, 0.3 * (k - 2)))
    _, report = learner.cycle(5.0)
    assert learner.fitted and report.refit and report.model_ok
