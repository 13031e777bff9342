"""The next target: a candidate set drawn over the box, scored by the configured rule (paper §III-B).

With ``viable_targets`` only candidates the blimp can reach and stop from inside the box
(``viable``) are scored.
"""
from typing import Callable, List

import numpy as np

from blimp_learning.active import select
from blimp_learning.active.flight import flight_select
from blimp_learning.online.config import LearnerConfig
from blimp_learning.online.linearise import model_predict
from blimp_learning.online.reports import CycleReport
from blimp_learning.online.viable import viable


def random_in_box(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, n: int = None) -> np.ndarray:
    """A uniform draw from the box [lo, hi]: one point (D,), or n rows (n, D)."""
    u = rng.random(lo.size if n is None else (n, lo.size))
    return lo + u * (hi - lo)


def viable_mask(predict: Callable, config: LearnerConfig, X: np.ndarray, lo: np.ndarray,
                hi: np.ndarray) -> np.ndarray:
    """Which state-actions X (N, D) may be asked for: all, or the viable ones (``viable_targets``)."""
    if not config.viable_targets or lo.size - config.n_actions != 2:
        return np.ones(len(X), dtype=bool)
    return viable(predict, X, float(lo[0]), float(hi[0]), config.dt)


def first_target(rng: np.random.Generator, config: LearnerConfig, lo: np.ndarray,
                 hi: np.ndarray) -> np.ndarray:
    """A random target before any model (seeded): uniform over the box, viable by the nominal model."""
    nominal = model_predict(None, False, config)
    while True:
        x = random_in_box(rng, lo, hi)
        if viable_mask(nominal, config, x[None], lo, hi)[0]:
            return x


def select_targets(gp, predict: Callable, config: LearnerConfig, rng: np.random.Generator, lo: np.ndarray,
                   hi: np.ndarray, model_inputs: Callable, s_now: np.ndarray, report: CycleReport,
                   t0: float = 2.5) -> tuple:
    """(targets x* = [s*, a*], converged) chosen by ``config.rule`` among ``n_candidates`` in the box.

    ``predict(S, A) -> (mean, var)`` is the model of s' the viability test uses; ``model_inputs``
    maps state-actions to the GP's inputs (a target holds its a*: a_prev = a*); ``s_now`` is where
    the blimp is (the 'flight' rule's start); ``t0`` [s], one retrain period, is added to its
    flight times. The best gain goes to ``report``; converged when it
    is below ``gain_threshold``. No viable candidate: no target, counted by the caller.
    """
    cand = random_in_box(rng, lo, hi, config.n_candidates)
    cand = cand[viable_mask(predict, config, cand, lo, hi)]
    if not len(cand):
        return [], False
    inputs = model_inputs(cand)
    if config.rule == 'flight':
        B0 = config.prior()[1]
        acc = float(np.abs(B0[1]).max()) / config.dt   # nominal ḣ change per second at |a| = 1
        q, report.best_gain = flight_select(gp, inputs, s_now, acc, float(hi[1]), t0)
        return [cand[q]], False
    rule = None if config.rule == 'default' else config.rule
    # The paper asks for the argmax of every output each round; fewer if fewer are viable.
    k = min(config.picks_per_round(), len(cand))
    idx, gains = select(gp, inputs, k, rule=rule, rng=rng, return_gains=True)
    report.best_gain = float(np.max(gains)) if np.size(gains) else float('nan')
    if config.gain_threshold > 0 and report.best_gain < config.gain_threshold:
        report.reason = 'best information gain below threshold'
        return [], True
    targets: List[np.ndarray] = [cand[i] for i in idx]
    return targets, False
