"""Which rule and seed the recorded learner ran with, found from its recorded targets (no rclpy)."""
from typing import Optional, Sequence, Tuple

import numpy as np

from blimp_learning.bag import rerun as rr
from blimp_learning.bag.recorded import Run
from blimp_learning.bag.rerun import Cycle, Reproduction, Transitions
from blimp_learning.bag.settings import RunSettings, with_changes
from blimp_learning.online.config import RULES
from blimp_learning.online.learner import OnlineLearner


def infer_rule(tr: Transitions, cycles: Sequence[Cycle], settings: RunSettings, run: Run,
               rules: Sequence[str] = RULES, sim_test=None) -> Tuple[str, Reproduction]:
    """The rule whose re-run reproduces the recorded targets, ``rules[0]`` (the configured) first.

    Before the first GP fit every rule draws the same random targets, so a wrong rule shows at
    a model-chosen target. The first rule's re-run stops at its first differing target; the
    others are tried on that one cycle, from the learner as it was just before it (no refit),
    and only those that choose the recorded target there are re-run from the start. The one
    that reproduces every target comes back complete with its learning curve (``sim_test`` as
    in ``rerun``); else the rule that matched longest, with its partial re-run.
    """
    if not rules:
        raise ValueError('infer_rule: no rules to try')

    def trial(rule: str) -> Reproduction:
        s = RunSettings(with_changes(settings.learner, rule=rule), settings.retrain_period,
                        settings.dt_tolerance, settings.tolerance)
        return rr.rerun(tr, cycles, s, run, sim_test=sim_test, stop_at_mismatch=True)

    first = trial(rules[0])
    best = (rules[0], first)
    if first.complete:
        return best
    others = list(rules[1:])
    if first.before_mismatch is not None:
        i = {rr.stamp_key(t): k for k, t in enumerate(run.targets.stamp)}[rr.stamp_key(first.first_mismatch)]
        others = [r for r in others if _cycle_matches(first.before_mismatch, r, first.first_mismatch, run, i)]
    for rule in others:
        rep = trial(rule)
        if rep.complete:
            return rule, rep
        if rep.matched > best[1].matched:
            best = (rule, rep)
    return best


def _cycle_matches(before: OnlineLearner, rule: str, t: float, run: Run, i: int) -> bool:
    learner = rr.snapshot(before)
    learner.config.rule = rule
    pub, _ = learner.cycle(t)
    return rr.matches_target(run, i, pub)


def infer_seed(settings: RunSettings, run: Run, seeds: Sequence[int] = range(1000)) -> Optional[int]:
    """The learner seed that draws the run's first recorded target, the configured one first.

    Until its first fit the learner draws targets at random from its seeded generator, the
    same for every rule, so one cycle of a fresh learner per seed (no fit: microseconds)
    identifies the seed. None if no seed tried draws it (another box, or not this learner).
    """
    if not len(run.targets.t):
        return None
    x0 = np.concatenate([run.targets.s_star[0], run.targets.a_star[0]])
    first = settings.learner.seed
    for seed in [first] + [s for s in seeds if s != first]:
        learner = OnlineLearner(with_changes(settings.learner, seed=int(seed)))
        pub, _ = learner.cycle(float(run.targets.stamp[0]))
        if pub is not None and np.allclose(np.concatenate([pub.s_star, pub.a_star]), x0, rtol=0, atol=1e-9):
            return int(seed)
    return None
