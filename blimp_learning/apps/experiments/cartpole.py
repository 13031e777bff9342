"""Fig. 3: the paper's cart-pole, 4-output 5-input MOGP, information gain vs an equally spaced grid.

Paper protocol (§V-B): the same 8 initial points for both methods, a 10-point test set, 15 runs,
errors in cm, cm/s, rad, rad/s. The grid baseline (MOGP-B) is the space-filling rule over a
4⁵ = 1024-point lattice of the box (``grid_design``): each pick is the lattice point farthest
from everything already observed, so the picks spread out over an equally spaced grid. Ours:
a 500-point test set and a random row. The 52-hyperparameter fits dominate the run time (a
fit at 48 points is ~200 pairs of a 4-output model), so the budget is 40 added points, the
hyperparameters are refit after every 8 added points (held, the new points conditioned on, in
between), each fit from the warm, default, nested-independent and 1 seeded random start, at
most 100 L-BFGS-B iterations per start.
"""
from blimp_learning.active import grid_design
from blimp_sim.dynamics import CartPole

from .runner import Method, Setup

METHODS = (
    Method('ig', 'paper', label='MOGP-A: information gain (paper rule)'),
    Method('grid', 'grid', pool='lattice', label='MOGP-B: equally spaced grid'),
    Method('random', 'random', label='MOGP + random'),
)
MAIN = ('ig', 'grid', 'random')
QUICK = ('ig', 'grid')
FULL = MAIN
PAIRS = (('ig', 'grid'), ('ig', 'random'), ('grid', 'random'))
REFERENCE = {'ig': 'grid', 'grid': 'grid', 'random': 'grid'}
DEFAULT_GROUP = ()
PLOT_DIMS = (2, 3, 4)


def setup(quick: bool = False) -> Setup:
    """The Fig. 3 setup; quick = a smoke run (16 points, small pool and test set)."""
    sim = CartPole.paper()
    box = sim.box
    s = Setup(name='cartpole', sim=sim, n_init=8, budget=48, n_candidates=1000,
              tests={'test10': 10, 'test500': 500}, noise_floor=list(sim.process_noise_std),
              output_names=('x', 'xdot', 'theta', 'thetadot'), output_units=('cm', 'cm/s', 'rad', 'rad/s'),
              output_scale=(100.0, 100.0, 1.0, 1.0), refit_every=8, restarts=1,
              max_iter=100, ref_size=100, lattice=grid_design(box.low, box.high, 1000))
    if quick:
        s.budget, s.n_candidates, s.restarts, s.max_iter = 16, 300, 0, 60
        s.tests = {'test10': 10, 'test200': 200}
    return s

