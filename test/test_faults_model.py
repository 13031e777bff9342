"""Numerical faults in the model, through the learner core: the last good model is kept and reported.

Faults are injected into the GP by monkeypatching (duplicated rows and near-singular data are
real). After each fault the learner must still publish a finite target and linearisation, its
model must predict exactly what it predicted before the fault, and the fault must be counted.
"""
import copy

import numpy as np
import pytest
from scipy.linalg import LinAlgError

import blimp_learning.gp.fit as gp_fit
import blimp_learning.gp.mogp as mogp
import blimp_learning.gp.posterior as posterior
from blimp_learning.online.config import LearnerConfig
from blimp_learning.online.learner import OnlineLearner
from blimp_learning.online.transitions import Transition
from blimp_sim.heave import BlimpHeave

PLANT = BlimpHeave.realistic()
PROBE = np.random.default_rng(7).uniform([-1, -0.6, -1], [1, 0.6, 1], (20, 3))


def reach(learner: OnlineLearner, t: float, x=None):
    """Observe a transition exactly at the current target (or at x) and run the cycle at t."""
    x = learner.target.copy() if x is None else np.asarray(x, float)
    s_next = PLANT.transitions(x[None])[0]          # noise-free, the motor settled on a
    learner.observe(Transition(t, x[:2], x[2:], s_next))
    return learner.cycle(t)


def grow(learner, n_points, t=0.0):
    if learner.target is None:
        learner.cycle(t)
    while len(learner.active) < n_points:
        t += 2.5
        reach(learner, t)
    return learner, t


@pytest.fixture(autouse=True, scope='module')
def one_blas_thread():
    """One BLAS thread: on 2 shared cores a threaded OpenBLAS made these small fits ~30x slower."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        yield
        return
    with threadpool_limits(1):
        yield


@pytest.fixture(scope='module')
def base():
    """One learner fitted on 5 points (one full fit, one incremental add); tests get copies."""
    cfg = LearnerConfig(noise_floor=0.01, n_candidates=200, restarts=0, refit_every=100, seed=3)
    learner, t = grow(OnlineLearner(cfg), 5)
    assert learner.fitted
    learner.model.gp.max_iter = 40      # the refits below test failure handling, not the optimum
    return learner, t


def fitted_learner(base, refit_every=1):
    """A copy of the fitted learner whose next point brings a full fit (refit_every=1)."""
    learner, t = copy.deepcopy(base[0]), base[1]
    learner.config.refit_every = refit_every
    learner.since_refit = 0
    return learner, t


def predictions(learner):
    mean, var = learner.model.predict(PROBE[:, :2], PROBE[:, 2:])
    return np.asarray(mean), np.asarray(var)


def assert_finite_publication(pub):
    assert pub is not None
    for v in (pub.s_star, pub.a_star, pub.A, pub.B, pub.f):
        assert np.all(np.isfinite(v))


def assert_fault_kept_last_good(learner, t, before, count='fit_failed'):
    n = learner.counts[count]
    seq = learner.model_seq
    pub, report = reach(learner, t)
    assert learner.counts[count] == n + 1
    assert not report.model_ok and 'kept the last' in report.reason
    assert learner.model_seq > seq                    # the new point is in the active set ...
    mean, var = predictions(learner)                  # ... but the model is the last good one
    np.testing.assert_array_equal(mean, before[0])
    np.testing.assert_array_equal(var, before[1])
    assert_finite_publication(pub)
    return report


def test_duplicated_training_rows_are_fitted_without_a_fault(base):
    learner, t = fitted_learner(base, refit_every=5)
    dup = learner.active[-1].x
    for k in range(5):       # the same transition five more times: four adds, then a full fit
        t += 2.5
        learner.target = dup.copy()
        pub, report = reach(learner, t, dup)
        assert report.model_ok, report.reason
        assert report.refit == (k == 4)
        assert_finite_publication(pub)
    X = np.array([tr.x for tr in learner.active])
    assert (np.all(X == dup, axis=1)).sum() == 6
    assert learner.counts['fit_failed'] == 0
    assert np.all(np.isfinite(predictions(learner)[0]))


def test_near_singular_covariance_keeps_a_finite_model(base):
    # Conflicting observations at one input with a noise floor of 1e-9: K + σ²I is near-singular.
    learner, t = fitted_learner(base, refit_every=3)
    learner.model.gp.noise_floor = 1e-9
    x = learner.active[-1].x
    for k in range(3):
        t += 2.5
        learner.target = x.copy()
        tr = Transition(t, x[:2], x[2:], x[:2] + 0.05 * (-1) ** k)
        learner.observe(tr)
        pub, report = learner.cycle(t)
        assert_finite_publication(pub)
        assert np.isfinite(report.nll) or not report.model_ok
    assert np.all(np.isfinite(predictions(learner)[0]))
    assert np.all(np.isfinite(learner.model.gp.params_['noise']))


def test_cholesky_failure_keeps_the_last_good_model_then_recovers(base, monkeypatch):
    learner, t = fitted_learner(base)
    before = predictions(learner)

    def not_pd(*args, **kwargs):
        raise LinAlgError('covariance is not positive definite even with jitter 1e-4')
    monkeypatch.setattr(posterior, 'cholesky', not_pd)
    report = assert_fault_kept_last_good(learner, t + 2.5, before)
    assert 'positive definite' in report.reason
    monkeypatch.undo()
    pub, report = reach(learner, t + 5.0)            # the next point brings a full fit again
    assert report.model_ok and report.refit
    assert_finite_publication(pub)
    assert len(learner.model.gp.X_) == len(learner.active)


def test_conditioning_failure_keeps_the_last_good_model(base, monkeypatch):
    learner, t = fitted_learner(base, refit_every=100)
    before = predictions(learner)

    def fails(*args, **kwargs):
        raise LinAlgError('covariance not positive definite')
    monkeypatch.setattr(posterior, 'cholesky', fails)   # conditioning on the new transitions, no refit
    assert_fault_kept_last_good(learner, t + 2.5, before)


@pytest.mark.parametrize('fault', ['raises', 'non_finite_params', 'non_finite_after_fit'])
def test_optimiser_fault_keeps_the_last_good_model(base, monkeypatch, fault):
    learner, t = fitted_learner(base)
    before = predictions(learner)
    if fault == 'raises':
        def minimize(*args, **kwargs):
            raise RuntimeError('ABNORMAL_TERMINATION_IN_LNSRCH')
        monkeypatch.setattr(gp_fit, 'minimize', minimize)
    elif fault == 'non_finite_params':
        def optimise(self, *args, **kwargs):
            return {k: np.full_like(v, np.nan) for k, v in self.params_.items()}, True, 'converged'
        monkeypatch.setattr(mogp, 'optimise', optimise)
    else:   # the fit "succeeds" but leaves non-finite hyperparameters behind
        real_fit = mogp.MOGP.fit

        def fit(self, *args, **kwargs):
            real_fit(self, *args, **kwargs)
            self.params_['noise'] = self.params_['noise'] * np.inf
            return self
        monkeypatch.setattr(mogp.MOGP, 'fit', fit)
    assert_fault_kept_last_good(learner, t + 2.5, before)


@pytest.mark.filterwarnings('ignore:MOGP fit failed')
def test_every_optimiser_start_failing_is_reported(base, monkeypatch):
    learner, t = fitted_learner(base)
    params = {k: v.copy() for k, v in learner.model.gp.params.items()}

    def no_likelihood(self, theta, eval_gradient=False):
        raise LinAlgError('not positive definite')
    monkeypatch.setattr(mogp.MarginalLikelihood, '__call__', no_likelihood)
    pub, report = reach(learner, t + 2.5)
    assert learner.counts['optimiser_failed'] == 1
    assert not report.model_ok and 'optimiser failed' in report.reason
    for k, v in learner.model.gp.params.items():   # the last good hyperparameters, new data
        np.testing.assert_allclose(v, params[k], rtol=1e-9)
    assert len(learner.model.gp.X_) == len(learner.active)
    assert_finite_publication(pub)


def test_a_failing_linearisation_publishes_the_nominal_model(base, monkeypatch):
    learner, t = fitted_learner(base)
    monkeypatch.setattr(learner.model, 'linearize', lambda s, a: (_ for _ in ()).throw(LinAlgError('x')))
    pub, _ = learner.cycle(t + 1.0)
    A0, B0 = learner.config.prior()
    np.testing.assert_array_equal(pub.A, A0)
    np.testing.assert_array_equal(pub.B, B0)
    assert_finite_publication(pub)
    assert learner.counts['prediction_fallback'] == 1


def test_a_failing_selection_is_counted_and_retried(base, monkeypatch):
    learner, t = fitted_learner(base, refit_every=100)
    import blimp_learning.online.targets as core
    monkeypatch.setattr(core, 'select', lambda *a, **k: (_ for _ in ()).throw(ValueError('bad gains')))
    pub, report = reach(learner, t + 2.5)
    assert pub is None and not report.model_ok and learner.counts['select_failed'] == 1
    monkeypatch.undo()
    pub, report = learner.cycle(t + 5.0)
    assert_finite_publication(pub)


def test_an_empty_learner_saves_and_restores(tmp_path):
    # The node saves every save_period from the start: before the first point too.
    learner = OnlineLearner(LearnerConfig())
    learner.save(tmp_path / 'empty.npz')
    again = OnlineLearner(LearnerConfig())
    again.restore(tmp_path / 'empty.npz')
    assert again.active == [] and not again.fitted
