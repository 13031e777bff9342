"""Fitting a MOGP's hyperparameters: starts, bounds and the L-BFGS-B runs (docs/architecture.md §5).

The objective is the model's (``likelihood.MarginalLikelihood``); the optimiser lives here,
outside the model (GPflow's habit). Every function takes the MOGP whose standardisation and
settings (``restarts``, ``seed``, ``max_iter``, floors) it uses; params are in internal
(standardised) units.
"""
import numpy as np
from scipy.linalg import LinAlgError

from .likelihood import Layout, MarginalLikelihood

# Search box and starts, in standardised units (inputs and outputs of unit spread).
LENGTH_BOUNDS = (1e-2, 1e3)
AMPLITUDE_BOUNDS = (1e-5, 1e2)
NOISE_MAX = 10.0
NOISE_FLOOR_DEFAULT = 1e-3   # × the output's std, when noise_floor is None
RANDOM_LENGTH = (0.2, 5.0)   # log-uniform box of the random starts
RANDOM_AMPLITUDE = (0.2, 1.5)
# The coupled start nested at the independent fit moves this share of each output's signal
# variance w² to the shared source (v² = share·w², w'² = (1 − share)·w², L = M): every output's own
# covariance is the independent fit's, only cross-covariances appear. A small share is slow: at
# v = 0.1 w the likelihood is flat in log v, and the start spent ~45 L-BFGS-B iterations leaving it.
NESTED_SHARE = 0.5
# Coupled starts are screened: each runs SCREEN_ITER L-BFGS-B iterations, then the SCREEN_KEEP best
# run on to convergence. Measured on 18 blimp fits (n = 32..100, next and delta, restarts=2): 3923
# coupled evaluations instead of 4822, mean log likelihood 0.25 nats lower (one fit lost 3.4 nats,
# the rest ≤ 1.1); test RMSE (8 seeds, 500 points) unchanged within seed noise.
SCREEN_ITER = 40
SCREEN_KEEP = 1
# L-BFGS-B correction pairs: 30 (scipy's default 10) cut evaluations ~20% at m(2D+3) = 18 params.
LBFGS_MEMORY = 30
LBFGS_FTOL = 2.220446049250313e-09   # L-BFGS-B relative reduction test (scipy's default)
# Iterations of a warm-only refit. Measured (bench data, 4 rows added, n = 32..200): after 10
# iterations from the warm params the likelihood is typically within 0.03 nats of where a
# converged run (15..120 iterations) ends; the full fit is the thorough one.
WARM_MAX_ITER = 10



def default_length_floor(X: np.ndarray) -> np.ndarray:
    """The length scales' lower bound (D,) in data units when length_floor is None."""
    return LENGTH_BOUNDS[0] * X.std(axis=0)


def search_bounds(model, layout: Layout, floor: np.ndarray, uy: np.ndarray) -> list:
    """L-BFGS-B bounds on θ (log space): floor, the noise lower bounds; uy, output units."""
    ux = np.tile(model._unit_x, layout.m)
    lx = np.tile(model.length_floor_ / model.x_scale_, layout.m)
    w_lo = max(AMPLITUDE_BOUNDS[0], model.amplitude_floor or 0.0) * uy
    lo = {'v': AMPLITUDE_BOUNDS[0] * uy, 'w': w_lo,
          'L': lx, 'M': lx, 'noise': floor}
    lx_hi = LENGTH_BOUNDS[1] * ux
    if model.length_ceiling is not None:
        ceiling = np.broadcast_to(np.asarray(model.length_ceiling, dtype=float), model.x_scale_.shape)
        lx_hi = np.minimum(lx_hi, np.tile(ceiling / model.x_scale_, layout.m))
    lx_hi = np.maximum(lx_hi, lx)   # a floor above the ceiling (or the data's 1e3 spreads) wins
    hi = {'v': AMPLITUDE_BOUNDS[1] * uy, 'w': AMPLITUDE_BOUNDS[1] * uy,
          'L': lx_hi, 'M': lx_hi,
          'noise': np.maximum(NOISE_MAX * uy, 10.0 * floor)}
    return list(zip(np.log(layout.pack_grad(lo)), np.log(layout.pack_grad(hi)), strict=True))

def units(model, outputs):
    """(output units, noise floors) in internal units for the listed outputs."""
    return model._unit_y[outputs], model.noise_floor_[outputs] / model.y_scale_[outputs]

def default_start(model, D: int, outputs=None) -> dict:
    """Default start (internal units): all outputs (coupled if the model is), or the listed ones."""
    idx = np.arange(model.n_outputs) if outputs is None else np.asarray(outputs)
    uy, floor = units(model, idx)
    shared = model.coupled and outputs is None
    amp = (np.sqrt(0.5) if shared else 1.0) * uy
    return {'v': amp.copy() if shared else np.zeros(idx.size),
            'L': np.tile(model._unit_x, (idx.size, 1)), 'w': amp,
            'M': np.tile(model._unit_x, (idx.size, 1)), 'noise': np.maximum(0.1 * uy, 2.0 * floor)}

def random_start(model, rng, D: int, outputs=None) -> dict:
    """A seeded random start (internal units), log-uniform over a plausible box."""
    idx = np.arange(model.n_outputs) if outputs is None else np.asarray(outputs)
    k, ux = idx.size, model._unit_x
    uy, floor = units(model, idx)

    def logu(lo, hi, shape):
        return np.exp(rng.uniform(np.log(lo), np.log(hi), shape))
    return {'v': logu(*RANDOM_AMPLITUDE, k) * uy, 'L': logu(*RANDOM_LENGTH, (k, D)) * ux,
            'w': logu(*RANDOM_AMPLITUDE, k) * uy, 'M': logu(*RANDOM_LENGTH, (k, D)) * ux,
            'noise': logu(floor, np.maximum(0.3 * uy, 3.0 * floor), k)}

def minimize(*args, **kwargs):
    """scipy.optimize.minimize, imported at the first fit.

    scipy.optimize is 0.15 s of the learner node's start-up, whose first targets need no fit.
    """
    from scipy.optimize import minimize as scipy_minimize
    return scipy_minimize(*args, **kwargs)


def run_starts(model, ml: MarginalLikelihood, starts: list, bounds: list, max_iter: int = None,
                ftol: float = LBFGS_FTOL, screen: int = None, keep: int = 1):
    """Maximise ml from each start θ; returns (best θ, best value) or (None, -inf).

    The best point any evaluation saw wins (a start counts even when L-BFGS-B fails).
    """
    lo, hi = np.array(bounds).T
    best = [None, -np.inf]

    def neg(theta):
        model.n_evals_ += 1
        try:
            f, g = ml(theta, eval_gradient=True)
        except (LinAlgError, ValueError, FloatingPointError):
            return 1e25, np.zeros_like(theta)
        if not (np.isfinite(f) and np.isfinite(g).all()):
            return 1e25, np.zeros_like(theta)
        if f > best[1]:
            best[:] = theta.copy(), f
        return -f, -g

    max_iter = model.max_iter if max_iter is None else max_iter

    def run(theta0, iters):
        try:
            res = minimize(neg, theta0, jac=True, method='L-BFGS-B', bounds=bounds,
                           options={'maxiter': iters, 'maxcor': LBFGS_MEMORY, 'ftol': ftol})
            return res.x, -res.fun, res.nit < iters
        except (ValueError, LinAlgError, FloatingPointError):
            f0, _ = neg(theta0)   # the start itself still counts
            return theta0, -f0, True

    starts = [np.clip(theta0, lo, hi) for theta0 in starts]
    if screen is None or len(starts) <= keep or screen >= max_iter:
        for theta0 in starts:
            run(theta0, max_iter)
        return best[0], best[1]
    ends = [run(theta0, screen) for theta0 in starts]
    order = np.argsort([-f if np.isfinite(f) else np.inf for _, f, _ in ends], kind='stable')
    for k in order[:keep]:
        x, f, done = ends[k]
        if not done and np.isfinite(f) and f > -1e24:
            run(x, max_iter - screen)
    return best[0], best[1]

def optimise(model, Z, t, y, warm, warm_only=False):
    """Best params (internal units) over the starts; (params, ok, message)."""
    m, D = model.n_outputs, Z.shape[1]
    warm_only = warm_only and warm is not None
    cap = WARM_MAX_ITER if warm_only else None
    if warm_only and model.coupled:
        return optimise_coupled(model, Z, t, y, [warm], None, cap)
    seeds = np.random.SeedSequence(model.seed).spawn(m + 1)
    indep = {'v': np.zeros(m), 'L': np.ones((m, D)), 'w': np.ones(m), 'M': np.ones((m, D)),
             'noise': np.ones(m)}
    # Independent GPs: the likelihood separates, so each output is its own small problem.
    for i in range(m):
        mask = t == i
        ml = MarginalLikelihood(Z[mask], np.zeros(mask.sum(), np.int64), y[mask], 1, False)
        starts = [] if warm_only else [default_start(model, D, [i])]
        if warm is not None:
            starts.insert(0, {'v': np.zeros(1), 'L': warm['M'][i:i + 1],
                              'w': np.hypot(warm['v'][i:i + 1], warm['w'][i:i + 1]),
                              'M': warm['M'][i:i + 1], 'noise': warm['noise'][i:i + 1]})
        rng = np.random.default_rng(seeds[i])
        starts += [] if warm_only else [random_start(model, rng, D, [i]) for _ in range(model.restarts)]
        uy_i, floor_i = units(model, [i])
        theta, _ = run_starts(model, ml, [ml.layout.pack(s) for s in starts],
                                    search_bounds(model, ml.layout, floor_i, uy_i), cap)
        if theta is None:
            return None, False, f'no start gave a finite likelihood for output {i}'
        q = ml.layout.unpack(theta)
        for k in ('w', 'M', 'noise'):
            indep[k][i] = q[k][0]
    indep['L'] = indep['M'].copy()
    if not model.coupled:
        return indep, True, 'independent fit'
    rng = np.random.default_rng(seeds[m])
    starts = [nested(indep), default_start(model, D)]
    starts += [random_start(model, rng, D) for _ in range(model.restarts)]
    if warm is not None:
        starts.insert(0, warm)
    return optimise_coupled(model, Z, t, y, starts, indep)

def nested(indep: dict) -> dict:
    """The coupled start nested at the independent fit (see NESTED_SHARE), internal units."""
    return dict(indep, v=np.sqrt(NESTED_SHARE) * indep['w'], w=np.sqrt(1.0 - NESTED_SHARE) * indep['w'])

def optimise_coupled(model, Z, t, y, starts, indep, max_iter=None):
    """Coupled fit from the starts; never below ``indep`` (the independent fit) if given."""
    ml = MarginalLikelihood(Z, t, y, model.n_outputs, True)
    layout = ml.layout
    uy, floor = units(model, np.arange(model.n_outputs))
    bounds = search_bounds(model, layout, floor, uy)
    lo_v = np.exp(np.array(bounds)[layout.slices['v'], 0])
    starts = [dict(s, v=np.maximum(s['v'], lo_v)) for s in starts]
    theta, f = run_starts(model, ml, [layout.pack(s) for s in starts], bounds, max_iter,
                                screen=SCREEN_ITER, keep=SCREEN_KEEP)
    if indep is not None:
        at_indep = layout.pack(dict(indep, v=lo_v))   # the independent model, up to v's bound
        f_indep = ml(at_indep)
        if theta is None or f_indep > f:
            theta, f = at_indep, f_indep
    if theta is None:
        return None, False, 'no start gave a finite likelihood'
    return layout.unpack(theta), True, 'coupled fit'


def set_transform(model, X: np.ndarray, Y: np.ndarray):
    """Set ``model``'s standardisation (normalize) and the data's own spread (for bounds and starts)."""
    x_std = X.std(axis=0)
    y_mean = np.array([np.mean(Y[np.isfinite(Y[:, i]), i]) for i in range(model.n_outputs)])
    y_std = np.array([np.std(Y[np.isfinite(Y[:, i]), i]) for i in range(model.n_outputs)])
    y_std = np.where(y_std > 0, y_std, np.maximum(np.abs(y_mean), 1.0))
    if model.normalize:
        model.x_mean_, model.x_scale_ = X.mean(axis=0), x_std
        model.y_mean_, model.y_scale_ = y_mean, y_std
    else:
        model.x_mean_, model.x_scale_ = np.zeros(X.shape[1]), np.ones(X.shape[1])
        model.y_mean_, model.y_scale_ = np.zeros(model.n_outputs), np.ones(model.n_outputs)
    # One "unit" of input and output spread, in internal units.
    model._unit_x = x_std / model.x_scale_
    model._unit_y = y_std / model.y_scale_
    floor = (NOISE_FLOOR_DEFAULT * y_std if model.noise_floor is None
             else np.broadcast_to(np.asarray(model.noise_floor, dtype=float), (model.n_outputs,)))
    if not np.all(np.isfinite(floor)) or np.any(floor <= 0):
        raise ValueError(f'noise_floor must be positive and finite, got {model.noise_floor}')
    model.noise_floor_ = np.array(floor, dtype=float)
    length = default_length_floor(X)
    if model.length_floor is not None:
        given = np.broadcast_to(np.asarray(model.length_floor, dtype=float), x_std.shape)
        if not np.all(np.isfinite(given)) or np.any(given < 0):
            raise ValueError(f'length_floor must be non-negative and finite, got {model.length_floor}')
        length = np.maximum(length, given)
    model.length_floor_ = length   # data units, (D,)
