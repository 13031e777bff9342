"""Where a flight's time goes: the learner's cycle by part, the sim and the controller.

The numpy closed loop of one flight (``experiments.settings.flight_loop``, config/*.yaml, seed
0, 300 s), its parts timed by wrapping them (no profiler's overhead on the numpy calls): the
learner's cycle and, within it, the hyperparameter fits, the posterior's update, the guard's
cross-validation, target selection, the change detector's scoring, the publication
(linearisation) and the copy of the last good model; the sim's step; the controller's law
(dlqr per publication) and command. Prints the mean cycle and each part's share, and a hash of
the published targets (equal across checkouts that fly the same flight).
Run: .venv/bin/python bench/bench_cycle.py [--duration 300] [--seed 0]
"""
import argparse
import copy
import hashlib
import time
from collections import Counter

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=300.0)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    import control  # noqa: F401 -- python-control's import is not the flight's

    from blimp_learning.apps.experiments.settings import flight_loop
    from blimp_learning.gp import dynamics_model
    from blimp_learning.online import learner as learner_module

    loop = flight_loop(args.seed, {})
    spent, calls = Counter(), Counter()

    def timed(obj, name, key):
        f = getattr(obj, name)

        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[key] += time.perf_counter() - t0
                calls[key] += 1
        setattr(obj, name, wrapper)

    for obj, name, key in ((loop.learner, 'cycle', 'learner cycle'),
                           (loop.learner, '_sync_posterior', '  posterior update (exact / sparse)'),
                           (loop.learner, '_apply_guard', '  guard (4-fold cross-validation)'),
                           (loop.learner, '_next_target', '  target selection'),
                           (loop.learner, '_score_change', '  change detector scoring'),
                           (loop.learner, '_publication', '  publication (linearisation)'),
                           (loop.learner, '_cover', '  coverage admissions'),
                           (dynamics_model.DynamicsModel, 'fit', '  hyperparameter fits'),
                           (loop.sim, 'step', 'sim step'),
                           (loop.supervisor, 'on_jacobians', 'controller law (dlqr)'),
                           (loop.supervisor, 'command', 'controller command'),
                           (loop.pairer, 'on_state', 'pairing')):
        timed(obj, name, key)
    deepcopy = copy.deepcopy

    def copied(x, *a, **k):
        t0 = time.perf_counter()
        try:
            return deepcopy(x, *a, **k)
        finally:
            spent['  copy of the last good model'] += time.perf_counter() - t0
    learner_module.copy.deepcopy = copied
    t0 = time.perf_counter()
    loop.run(args.duration)
    wall = time.perf_counter() - t0
    rows = np.array([(t, p.model_seq, *p.s_star, *p.a_star, *np.ravel(p.A), *np.ravel(p.B), *p.f)
                     for t, p in loop.record.publications])
    cycles = calls['learner cycle']
    targets = hashlib.sha256(rows.tobytes()).hexdigest()[:16]
    print(f'{args.duration:.0f} s flight, seed {args.seed}: {wall:.2f} s wall; {cycles} learner cycles, mean '
          f'{1e3 * spent["learner cycle"] / cycles:.1f} ms; targets {targets}')
    for key in ('learner cycle', *sorted((k for k in spent if k.startswith('  ')), key=lambda k: -spent[k]),
                'sim step', 'controller law (dlqr)', 'controller command', 'pairing'):
        print(f'{key:38s} {spent[key]:7.2f} s  {100 * spent[key] / wall:5.1f} % of the flight  '
              f'{1e3 * spent[key] / max(cycles, 1):6.1f} ms per cycle')


if __name__ == '__main__':
    main()
