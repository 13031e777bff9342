"""Fig. 2: the paper-preset simulated blimp, MOGP + information gain vs random vs independent GPs.

Paper protocol (§V-A): the same 4 initial points for every method, up to 56 training points,
hyperparameters refit after every 4 added points, 15 runs, a test set of 4 random points. The
500-point test set is ours: 4 points cannot support a conclusion. Noise: the paper preset's
process noise, std 0.01 on h' and ḣ', which is also the MOGP's noise floor (docs/architecture.md §5).

Fits (the run time): the hyperparameters are refit after every 4 added points as in the paper
(in between, the new points are conditioned on with them held), each refit from the warm,
default, nested-independent and 2 seeded random starts, at most 200 L-BFGS-B iterations per
start. The committed run took 7 min wall with the seeds split over 3 niced processes
(``--first-seed``) on this shared 2-core machine. A cheaper schedule (``--refit-at 8,16,32
--restarts 0 --max-iter 60``) picked the same default rule (MI) but flattered information gain:
3 of the 12 verdicts differ (docs/results/blimp/summary_cheap_schedule.md).
"""
from blimp_sim.dynamics import BlimpHeave

from .runner import Method, Setup

METHODS = (
    Method('ig', 'paper', label='MOGP + information gain (paper rule)'),
    Method('random', 'random', label='MOGP + random'),
    Method('indep-random', 'random', coupled=False, label='independent GPs + random'),
    Method('joint', 'joint', label='MOGP + joint gain'),
    Method('alc', 'alc', label='MOGP + ALC'),
    Method('mi', 'mi', label='MOGP + MI'),
    Method('ig-delta', 'paper', output='delta', label='Δ: MOGP + information gain'),
    Method('random-delta', 'random', output='delta', label='Δ: MOGP + random'),
    Method('joint-delta', 'joint', output='delta', label='Δ: MOGP + joint gain'),
    Method('alc-delta', 'alc', output='delta', label='Δ: MOGP + ALC'),
    Method('mi-delta', 'mi', output='delta', label='Δ: MOGP + MI'),
)
MAIN = ('ig', 'random', 'indep-random')          # the paper's three rows
QUICK = MAIN
# The full run: the next-target ALC and MI rows are selectable but left out (they cost as much as
# every other row and the default rule is chosen among the Δ rows, the DynamicsModel's default).
FULL = tuple(m.name for m in METHODS if m.name not in ('alc', 'mi'))
PAIRS = (('ig', 'random'), ('ig', 'indep-random'), ('random', 'indep-random'),
         ('ig-delta', 'random-delta'), ('mi-delta', 'random-delta'), ('ig-delta', 'ig'))
REFERENCE = {m.name: ('random-delta' if m.output == 'delta' else 'random') for m in METHODS}
# The informative rules with the DynamicsModel's default (Δ) targets, ranked by points to random's
# error on this blimp; DEFAULT_RULE itself is chosen across systems (experiments/rules.py).
DEFAULT_GROUP = ('ig-delta', 'joint-delta', 'alc-delta', 'mi-delta')
PLOT_DIMS = (0, 1, 2)


def setup(quick: bool = False) -> Setup:
    """The Fig. 2 setup; quick = a smoke run of a minute or two (12 points, smaller pool and test set)."""
    sim = BlimpHeave.paper()
    s = Setup(name='blimp', sim=sim, n_init=4, budget=56, n_candidates=1000,
              tests={'test4': 4, 'test500': 500}, noise_floor=list(sim.process_noise_std),
              output_names=('h', 'hdot'), output_units=('m', 'm/s'), output_scale=(1.0, 1.0),
              refit_every=4, restarts=2, max_iter=200, ref_size=100)
    if quick:
        s.budget, s.n_candidates, s.restarts, s.max_iter = 12, 300, 0, 100
        s.tests = {'test4': 4, 'test200': 200}
    return s
