"""Multi-output GP regressor with the process-convolution covariance (docs/architecture.md §5, §10).

Settings live in the constructor; everything learned ends in ``_`` (sklearn style).

Posterior state, for code that scores or conditions on candidates (e.g. greedy batches):
    ``Xt_`` (P, D)   training inputs of the observed (input, output) pairs, standardised
    ``t_``  (P,)     output index of each pair (``train_inputs(i)`` gives output i's inputs)
    ``yt_`` (P,)     standardised targets;  ``L_`` (P, P) lower Cholesky factor of K + σ²I
    ``alpha_`` (P,)  K⁻¹ yt_;  ``params_`` the params dict in standardised units
    standardisation z = (x − x_mean_)/x_scale_, y_i = y_mean_i + y_scale_i · f_i
Pairs from ``fit`` are ordered by output; pairs from ``add`` follow in arrival order.
"""
import time
import warnings

import numpy as np
from scipy.linalg import LinAlgError
from scipy.optimize import minimize

from . import io as model_file
from .kernel import check_params
from .likelihood import Layout, MarginalLikelihood
from .posterior import PREDICT_BLOCK, ExactPosterior
from .sparse import SparsePosterior
from .validation import check_inputs, check_outputs, check_training_data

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


def _exact_attribute(name: str, doc: str) -> property:
    """A read-only MOGP attribute that is the exact posterior's ``name``."""
    return property(lambda self: getattr(self._exact_posterior(), name), doc=doc)


class MOGP:
    """Process-convolution multi-output GP: one shared source, one own source per output.

    n_outputs: m.  normalize: standardise inputs and outputs inside (params still reported in
    data units).  coupled=False: independent GPs (v fixed at 0).  restarts: seeded random
    starts besides the warm, default and (coupled) nested-independent starts.
    noise_floor: lower bound of the noise std σ in data units, scalar or (m,); None means
    1e-3 × each output's std. Set it to the sensor noise: fitted noise runs to its bound.
    max_iter: L-BFGS-B iterations per start.
    length_floor: lower bound of the length scales L and M in data units, scalar or (D,); None
    means 1e-2 × each input's std. Set it to the scale below which the function is known not to
    vary: with few noisy points, maximum likelihood otherwise explains noise by length scales
    shorter than the spacing of the data, and the mean overfits.
    """

    def __init__(self, n_outputs: int = 2, normalize: bool = True, coupled: bool = True,
                 restarts: int = 2, seed: int = 0, noise_floor=None, max_iter: int = 500,
                 length_floor=None):
        if int(n_outputs) < 1:
            raise ValueError(f'n_outputs must be at least 1, got {n_outputs}')
        if int(restarts) < 0:
            raise ValueError(f'restarts must be non-negative, got {restarts}')
        self.n_outputs = int(n_outputs)
        self.normalize = bool(normalize)
        self.coupled = bool(coupled)
        self.restarts = int(restarts)
        self.seed = int(seed)
        self.noise_floor = noise_floor
        self.max_iter = int(max_iter)
        self.length_floor = length_floor

    _exact = None    # ExactPosterior of the last fit (add extends it while not sparse)
    sparse_ = None   # SparsePosterior of condition_sparse, or None

    # ------------------------------------------------------------------ state helpers
    @property
    def is_fitted(self) -> bool:
        """True once fit has run."""
        return self._exact is not None

    def _require_fitted(self):
        if not self.is_fitted:
            raise ValueError('this MOGP is not fitted yet: call fit(X, Y) first')

    @property
    def n_inputs(self) -> int:
        """D, the input dimension of the fitted data."""
        self._require_fitted()
        return self.Xt_.shape[1]

    @property
    def params(self) -> dict:
        """Params dict in data units: v (m,), L (m, D), w (m,), M (m, D), noise (m,) (σ, a std)."""
        self._require_fitted()
        return self._to_data(self.params_)

    @property
    def noise_var(self) -> np.ndarray:
        """σ_i² per output in data units, (m,): the Δ_i(x) = ½ log(1 + var_i/σ_i²) denominator."""
        return self.params['noise'] ** 2

    def train_inputs(self, i: int) -> np.ndarray:
        """Inputs (n_i, D), in data units, at which output i is observed."""
        self._require_fitted()
        return self.Xt_[self.t_ == i] * self.x_scale_ + self.x_mean_

    def _to_data(self, p: dict) -> dict:
        ys, xs = self.y_scale_, self.x_scale_
        return {'v': p['v'] * ys, 'L': p['L'] * xs, 'w': p['w'] * ys, 'M': p['M'] * xs,
                'noise': p['noise'] * ys}

    def _to_internal(self, p: dict) -> dict:
        ys, xs = self.y_scale_, self.x_scale_
        return {'v': p['v'] / ys, 'L': p['L'] / xs, 'w': p['w'] / ys, 'M': p['M'] / xs,
                'noise': p['noise'] / ys}

    @staticmethod
    def default_length_floor(X: np.ndarray) -> np.ndarray:
        """The length scales' lower bound (D,) in data units when length_floor is None."""
        return LENGTH_BOUNDS[0] * X.std(axis=0)

    def _set_transform(self, X: np.ndarray, Y: np.ndarray):
        """Standardisation (normalize) and the data's own spread (for bounds and starts)."""
        x_std = X.std(axis=0)
        y_mean = np.array([np.mean(Y[np.isfinite(Y[:, i]), i]) for i in range(self.n_outputs)])
        y_std = np.array([np.std(Y[np.isfinite(Y[:, i]), i]) for i in range(self.n_outputs)])
        y_std = np.where(y_std > 0, y_std, np.maximum(np.abs(y_mean), 1.0))
        if self.normalize:
            self.x_mean_, self.x_scale_ = X.mean(axis=0), x_std
            self.y_mean_, self.y_scale_ = y_mean, y_std
        else:
            self.x_mean_, self.x_scale_ = np.zeros(X.shape[1]), np.ones(X.shape[1])
            self.y_mean_, self.y_scale_ = np.zeros(self.n_outputs), np.ones(self.n_outputs)
        # One "unit" of input and output spread, in internal units.
        self._unit_x = x_std / self.x_scale_
        self._unit_y = y_std / self.y_scale_
        floor = (NOISE_FLOOR_DEFAULT * y_std if self.noise_floor is None
                 else np.broadcast_to(np.asarray(self.noise_floor, dtype=float), (self.n_outputs,)))
        if not np.all(np.isfinite(floor)) or np.any(floor <= 0):
            raise ValueError(f'noise_floor must be positive and finite, got {self.noise_floor}')
        self.noise_floor_ = np.array(floor, dtype=float)
        length = self.default_length_floor(X)
        if self.length_floor is not None:
            given = np.broadcast_to(np.asarray(self.length_floor, dtype=float), x_std.shape)
            if not np.all(np.isfinite(given)) or np.any(given < 0):
                raise ValueError(f'length_floor must be non-negative and finite, got {self.length_floor}')
            length = np.maximum(length, given)
        self.length_floor_ = length   # data units, (D,)

    def _pairs(self, X: np.ndarray, Y: np.ndarray):
        """Observed (input, output) pairs ordered by output: Z (P, D), t (P,), y (P,), standardised."""
        Z = (X - self.x_mean_) / self.x_scale_
        rows, outs = np.nonzero(np.isfinite(Y).T)   # output-major order
        y = (Y[outs, rows] - self.y_mean_[rows]) / self.y_scale_[rows]
        return Z[outs], rows.astype(np.int64), y

    # ------------------------------------------------------------------ fitting
    def fit(self, X, Y, params: dict = None, optimize: bool = True, warm_only: bool = False) -> 'MOGP':
        """Fit to X (N, D), Y (N, m) (NaN = not observed) and return self.

        optimize=True maximises the log marginal likelihood from the warm start (``params``
        if given, else the current params), a default start, the independent fit with part of
        its signal on the shared source (coupled only; the result is never below the independent
        model's likelihood) and
        ``restarts`` seeded random starts; the best likelihood wins (coupled starts are screened
        for SCREEN_ITER iterations, the best runs on to convergence). If every start fails, the
        previous params are kept and ``last_fit_ok_`` is False (with a RuntimeWarning).
        optimize=False conditions on the data with ``params`` (default: the current params);
        on a fitted model it keeps the current standardisation, so it equals ``add`` of the
        same rows. warm_only=True (a fast refit between full ones) takes at most WARM_MAX_ITER
        L-BFGS-B iterations from the warm start alone; a full fit is the robust one (warm-only
        refits can collapse to noise).
        """
        m = self.n_outputs
        X, Y = check_training_data(X, Y, m)
        D = X.shape[1]
        if self.is_fitted and self.Xt_.shape[1] != D:
            raise ValueError(f'X has {D} columns but this model was fit with {self.Xt_.shape[1]}; '
                             'use a new MOGP for a different input dimension')
        given = None if params is None else check_params(params, m, D)
        if given is not None and not self.coupled and np.any(given['v'] != 0):
            raise ValueError("coupled=False is the independent model: params['v'] must be zero")
        previous = self.params if self.is_fitted else None
        t0 = time.perf_counter()
        if optimize or not self.is_fitted:
            self._set_transform(X, Y)
        self.X_, self.Y_ = X.copy(), Y.copy()
        Z, t, y = self._pairs(X, Y)
        self.n_evals_ = 0
        self.jitter_ = 0.0
        if optimize:
            warm = given if given is not None else previous
            p, ok, message = self._optimise(Z, t, y, None if warm is None else self._to_internal(warm),
                                            warm_only)
            if not ok:
                warnings.warn(f'MOGP fit failed ({message}); keeping the last good params',
                              RuntimeWarning, stacklevel=2)
                p = self._to_internal(previous) if previous is not None else self._default(D)
        else:
            start = given if given is not None else previous
            p = self._to_internal(start) if start is not None else self._default(D)
            ok, message = True, 'fixed params'
        self.params_ = p
        self.last_fit_ok_, self.fit_message_ = ok, message
        self._condition(Z, t, y)
        self.fit_time_ = time.perf_counter() - t0
        return self

    def _bounds(self, layout: Layout, floor: np.ndarray, uy: np.ndarray) -> list:
        """L-BFGS-B bounds on θ (log space): floor, the noise lower bounds; uy, output units."""
        ux = np.tile(self._unit_x, layout.m)
        lx = np.tile(self.length_floor_ / self.x_scale_, layout.m)
        lo = {'v': AMPLITUDE_BOUNDS[0] * uy, 'w': AMPLITUDE_BOUNDS[0] * uy,
              'L': lx, 'M': lx, 'noise': floor}
        lx_hi = np.maximum(LENGTH_BOUNDS[1] * ux, lx)   # a floor above the data's 1e3 spreads wins
        hi = {'v': AMPLITUDE_BOUNDS[1] * uy, 'w': AMPLITUDE_BOUNDS[1] * uy,
              'L': lx_hi, 'M': lx_hi,
              'noise': np.maximum(NOISE_MAX * uy, 10.0 * floor)}
        return list(zip(np.log(layout.pack_grad(lo)), np.log(layout.pack_grad(hi)), strict=True))

    def _units(self, outputs):
        """(output units, noise floors) in internal units for the listed outputs."""
        return self._unit_y[outputs], self.noise_floor_[outputs] / self.y_scale_[outputs]

    def _default(self, D: int, outputs=None) -> dict:
        """Default start (internal units): all outputs (coupled if the model is), or the listed ones."""
        idx = np.arange(self.n_outputs) if outputs is None else np.asarray(outputs)
        uy, floor = self._units(idx)
        shared = self.coupled and outputs is None
        amp = (np.sqrt(0.5) if shared else 1.0) * uy
        return {'v': amp.copy() if shared else np.zeros(idx.size),
                'L': np.tile(self._unit_x, (idx.size, 1)), 'w': amp,
                'M': np.tile(self._unit_x, (idx.size, 1)), 'noise': np.maximum(0.1 * uy, 2.0 * floor)}

    def _random(self, rng, D: int, outputs=None) -> dict:
        """A seeded random start (internal units), log-uniform over a plausible box."""
        idx = np.arange(self.n_outputs) if outputs is None else np.asarray(outputs)
        k, ux = idx.size, self._unit_x
        uy, floor = self._units(idx)

        def logu(lo, hi, shape):
            return np.exp(rng.uniform(np.log(lo), np.log(hi), shape))
        return {'v': logu(*RANDOM_AMPLITUDE, k) * uy, 'L': logu(*RANDOM_LENGTH, (k, D)) * ux,
                'w': logu(*RANDOM_AMPLITUDE, k) * uy, 'M': logu(*RANDOM_LENGTH, (k, D)) * ux,
                'noise': logu(floor, np.maximum(0.3 * uy, 3.0 * floor), k)}

    def _run_starts(self, ml: MarginalLikelihood, starts: list, bounds: list, max_iter: int = None,
                    ftol: float = LBFGS_FTOL, screen: int = None, keep: int = 1):
        """Maximise ml from each start θ; returns (best θ, best value) or (None, -inf).

        The best point any evaluation saw wins (a start counts even when L-BFGS-B fails).
        """
        lo, hi = np.array(bounds).T
        best = [None, -np.inf]

        def neg(theta):
            self.n_evals_ += 1
            try:
                f, g = ml(theta, eval_gradient=True)
            except (LinAlgError, ValueError, FloatingPointError):
                return 1e25, np.zeros_like(theta)
            if not (np.isfinite(f) and np.isfinite(g).all()):
                return 1e25, np.zeros_like(theta)
            if f > best[1]:
                best[:] = theta.copy(), f
            return -f, -g

        max_iter = self.max_iter if max_iter is None else max_iter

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

    def _optimise(self, Z, t, y, warm, warm_only=False):
        """Best params (internal units) over the starts; (params, ok, message)."""
        m, D = self.n_outputs, Z.shape[1]
        warm_only = warm_only and warm is not None
        cap = WARM_MAX_ITER if warm_only else None
        if warm_only and self.coupled:
            return self._optimise_coupled(Z, t, y, [warm], None, cap)
        seeds = np.random.SeedSequence(self.seed).spawn(m + 1)
        indep = {'v': np.zeros(m), 'L': np.ones((m, D)), 'w': np.ones(m), 'M': np.ones((m, D)),
                 'noise': np.ones(m)}
        # Independent GPs: the likelihood separates, so each output is its own small problem.
        for i in range(m):
            mask = t == i
            ml = MarginalLikelihood(Z[mask], np.zeros(mask.sum(), np.int64), y[mask], 1, False)
            starts = [] if warm_only else [self._default(D, [i])]
            if warm is not None:
                starts.insert(0, {'v': np.zeros(1), 'L': warm['M'][i:i + 1],
                                  'w': np.hypot(warm['v'][i:i + 1], warm['w'][i:i + 1]),
                                  'M': warm['M'][i:i + 1], 'noise': warm['noise'][i:i + 1]})
            rng = np.random.default_rng(seeds[i])
            starts += [] if warm_only else [self._random(rng, D, [i]) for _ in range(self.restarts)]
            uy_i, floor_i = self._units([i])
            theta, _ = self._run_starts(ml, [ml.layout.pack(s) for s in starts],
                                        self._bounds(ml.layout, floor_i, uy_i), cap)
            if theta is None:
                return None, False, f'no start gave a finite likelihood for output {i}'
            q = ml.layout.unpack(theta)
            for k in ('w', 'M', 'noise'):
                indep[k][i] = q[k][0]
        indep['L'] = indep['M'].copy()
        if not self.coupled:
            return indep, True, 'independent fit'
        rng = np.random.default_rng(seeds[m])
        starts = [self._nested(indep), self._default(D)]
        starts += [self._random(rng, D) for _ in range(self.restarts)]
        if warm is not None:
            starts.insert(0, warm)
        return self._optimise_coupled(Z, t, y, starts, indep)

    @staticmethod
    def _nested(indep: dict) -> dict:
        """The coupled start nested at the independent fit (see NESTED_SHARE), internal units."""
        return dict(indep, v=np.sqrt(NESTED_SHARE) * indep['w'], w=np.sqrt(1.0 - NESTED_SHARE) * indep['w'])

    def _optimise_coupled(self, Z, t, y, starts, indep, max_iter=None):
        """Coupled fit from the starts; never below ``indep`` (the independent fit) if given."""
        ml = MarginalLikelihood(Z, t, y, self.n_outputs, True)
        layout = ml.layout
        uy, floor = self._units(np.arange(self.n_outputs))
        bounds = self._bounds(layout, floor, uy)
        lo_v = np.exp(np.array(bounds)[layout.slices['v'], 0])
        starts = [dict(s, v=np.maximum(s['v'], lo_v)) for s in starts]
        theta, f = self._run_starts(ml, [layout.pack(s) for s in starts], bounds, max_iter,
                                    screen=SCREEN_ITER, keep=SCREEN_KEEP)
        if indep is not None:
            at_indep = layout.pack(dict(indep, v=lo_v))   # the independent model, up to v's bound
            f_indep = ml(at_indep)
            if theta is None or f_indep > f:
                theta, f = at_indep, f_indep
        if theta is None:
            return None, False, 'no start gave a finite likelihood'
        return layout.unpack(theta), True, 'coupled fit'

    # ------------------------------------------------------------------ posterior
    def _condition(self, Z, t, y):
        """The exact posterior for pairs (Z, t, y) under params_ (any sparse one is dropped)."""
        exact = ExactPosterior(self.params_, Z, t, y, self.params_['noise'] ** 2 + self.jitter_)
        self.jitter_ += exact.jitter
        self._exact, self.sparse_ = exact, None
        self._update_lml()

    def _update_lml(self):
        self.lml_ = self._exact.log_likelihood() - float(np.sum(np.log(self.y_scale_[self.t_])))

    def _exact_posterior(self) -> ExactPosterior:
        if self._exact is None:
            raise AttributeError('this MOGP is not fitted yet: call fit(X, Y) first')
        return self._exact

    # The exact posterior's state under the names of the module docstring (bench/ and tests read them).
    Xt_ = _exact_attribute('X', '(P, D) standardised inputs of the observed pairs.')
    t_ = _exact_attribute('t', '(P,) output index of each pair.')
    yt_ = _exact_attribute('y', '(P,) standardised targets.')
    L_ = _exact_attribute('L', '(P, P) lower Cholesky factor of K + σ²I.')
    alpha_ = _exact_attribute('alpha', '(P,) (K + σ²I)⁻¹ yt_.')

    @property
    def posterior_(self):
        """The posterior predictions come from: the sparse one if conditioned, else the exact one."""
        return self.sparse_ if self.sparse_ is not None else self._exact_posterior()

    def add(self, X, Y) -> 'MOGP':
        """Condition on more rows X (k, D), Y (k, m) without refitting hyperparameters.

        Extends the Cholesky factor by a block (O(P² k)), so the result equals a fit with
        optimize=False on all rows; the rows are also kept for the next fit.
        """
        self._require_fitted()
        X = check_inputs(X, self.n_inputs)
        Y = check_outputs(Y, X.shape[0], self.n_outputs)
        if self.sparse_ is not None:
            self.sparse_.add(*self._pairs(X, Y))
            return self
        self.X_, self.Y_ = np.vstack([self.X_, X]), np.vstack([self.Y_, Y])
        extra = self._exact.add(*self._pairs(X, Y))
        if extra:
            warnings.warn(f'add needed extra jitter {extra:.3g} on the new rows', RuntimeWarning,
                          stacklevel=2)
        self._update_lml()
        return self

    # ------------------------------------------------------------------ sparse posterior
    @property
    def is_sparse(self) -> bool:
        """True when the posterior is the sparse one of :meth:`condition_sparse`."""
        return self.sparse_ is not None

    def condition_sparse(self, Xu, X, Y) -> 'MOGP':
        """Condition on rows X (N, D), Y (N, m) through inducing inputs Xu (M, D), params fixed.

        The DTC posterior of ``sparse.SparsePosterior``: every row informs the mean and variance,
        at O(N·(M·m)²) now and O((M·m)²) per row added later (``add``) or forgotten (``forget``).
        The hyperparameters and ``log_marginal_likelihood`` stay those of the last ``fit``.
        """
        self._require_fitted()
        Zu = self._standardise(Xu)
        X = check_inputs(X, self.n_inputs)
        Y = check_outputs(Y, X.shape[0], self.n_outputs)
        sp = SparsePosterior(self.params_, Zu, self.params_['noise'] ** 2 + self.jitter_)
        sp.add(*self._pairs(X, Y))
        self.sparse_ = sp
        return self

    def _sparse_rows(self, X, Y):
        self._require_fitted()
        if self.sparse_ is None:
            raise ValueError('this MOGP has no sparse posterior: call condition_sparse first')
        X = check_inputs(X, self.n_inputs)
        return self._pairs(X, check_outputs(Y, X.shape[0], self.n_outputs))

    def forget(self, X, Y) -> 'MOGP':
        """Remove rows conditioned on before from the sparse posterior (a sliding window)."""
        rows = self._sparse_rows(X, Y)
        self.sparse_.remove(*rows)
        return self

    def set_inducing(self, Xu, X, Y) -> 'MOGP':
        """Move the sparse posterior's inducing inputs to Xu (M', D); X, Y: the rows it holds."""
        Z, t, y = self._sparse_rows(X, Y)
        self.sparse_.set_inducing(self._standardise(Xu), Z, t, y)
        return self

    def held_out_mean(self, X, Y, folds) -> np.ndarray:
        """Mean (N, m) at each row of X from the posterior without that row's fold, data units.

        Cross-validation with the hyperparameters kept. X (N, D), Y (N, m): rows the posterior
        holds (for the exact posterior, the newest N it was conditioned on, in order); ``folds``:
        index arrays into them. A row in no fold, or an unobserved output, is NaN.
        """
        self._require_fitted()
        X = check_inputs(X, self.n_inputs)
        Y = check_outputs(Y, X.shape[0], self.n_outputs)
        if self.sparse_ is not None:
            Z, t, y = self._pairs(X, Y)
            row = np.nonzero(np.isfinite(Y).T)[1]   # the row of each pair (output-major)
            blocks = [np.flatnonzero(np.isin(row, f)) for f in folds]
            mean = self.sparse_.held_out_mean(Z, t, y, blocks)
        else:
            first = self.X_.shape[0] - X.shape[0]
            if first < 0 or not np.array_equal(X, self.X_[first:]):
                raise ValueError('X must be the newest rows the exact posterior was conditioned on')
            t, row = self.t_, np.nonzero(np.isfinite(self.Y_).T)[1] - first
            mean = self._exact.held_out_mean([np.flatnonzero(np.isin(row, f)) for f in folds])
        out = np.full(Y.shape, np.nan)
        mine = row >= 0
        out[row[mine], t[mine]] = mean[mine]
        return out * self.y_scale_ + self.y_mean_

    @property
    def inducing_inputs(self) -> np.ndarray:
        """Inducing inputs (M, D) in data units of the sparse posterior."""
        return self.sparse_.Z * self.x_scale_ + self.x_mean_

    def log_marginal_likelihood(self, theta=None, eval_gradient: bool = False):
        """Log marginal likelihood in data units (normalize: of the centred data, scaling included).

        theta None: the current params' value (float). Otherwise theta is the log-parameter
        vector in standardised units in the :class:`Layout` order (see ``theta_``); returns
        the value, or (value, gradient w.r.t. theta) with eval_gradient.
        """
        self._require_fitted()
        if theta is None:
            if eval_gradient:
                theta = self.theta_
            else:
                return self.lml_
        ml = MarginalLikelihood(self.Xt_, self.t_, self.yt_, self.n_outputs, self.coupled, self.jitter_)
        shift = float(np.sum(np.log(self.y_scale_[self.t_])))
        out = ml(np.asarray(theta, dtype=float), eval_gradient)
        if eval_gradient:
            return out[0] - shift, out[1]
        return out - shift

    @property
    def theta_(self) -> np.ndarray:
        """Current log-parameters (standardised units), Layout(m, D, coupled) order."""
        self._require_fitted()
        return Layout(self.n_outputs, self.n_inputs, self.coupled).pack(self.params_)

    def _standardise(self, Xs) -> np.ndarray:
        return (check_inputs(Xs, self.n_inputs, 'Xs') - self.x_mean_) / self.x_scale_

    def predict(self, Xs, full_cov: bool = False, include_noise: bool = False):
        """Predictive mean (n, m) and variance (n, m) of the latent outputs at Xs (n, D).

        full_cov=True gives the cross-covariance of the m outputs at each point, (n, m, m).
        include_noise adds σ_i² (the variance of a new observation). Vectorised over Xs.
        """
        self._require_fitted()
        Z = self._standardise(Xs)
        m, n = self.n_outputs, Z.shape[0]
        noise = np.diag(self.params_['noise'] ** 2)
        mean = np.empty((n, m))
        cov = np.empty((n, m, m) if full_cov else (n, m))
        posterior = self.posterior_
        for s in range(0, n, PREDICT_BLOCK):
            rows = slice(s, s + PREDICT_BLOCK)
            mean[rows], cov[rows] = posterior.predict(Z[rows], full_cov)
        if include_noise:
            cov += noise[None] if full_cov else np.diag(noise)[None]
        mean = mean * self.y_scale_ + self.y_mean_
        if full_cov:
            idx = np.arange(m)
            cov[:, idx, idx] = np.maximum(cov[:, idx, idx], 0.0)
            return mean, cov * np.outer(self.y_scale_, self.y_scale_)
        return mean, np.maximum(cov, 0.0) * self.y_scale_ ** 2

    def posterior_cov(self, Xa, Xb=None) -> np.ndarray:
        """Latent posterior covariance between all outputs at Xa (n_a, D) and Xb (n_b, D).

        Returns (n_a, m, n_b, m) in data units (Xb defaults to Xa): what greedy batch
        selection needs to condition candidates on points already picked.
        """
        self._require_fitted()
        m = self.n_outputs
        Za = self._standardise(Xa)
        Zb = Za if Xb is None else self._standardise(Xb)
        cov = self.posterior_.cov(Za, Zb).reshape(m, Za.shape[0], m, Zb.shape[0]).transpose(1, 0, 3, 2)
        return cov * np.outer(self.y_scale_, self.y_scale_)[None, :, None, :]

    def jacobian(self, x) -> np.ndarray:
        """Jacobian d mean / d x: (m, D) at one point x (D,), or (n, m, D) for x (n, D). Analytic."""
        self._require_fitted()
        x = np.asarray(x, dtype=float)
        single = x.ndim == 1
        Z = self._standardise(x[None] if single else x)
        posterior = self.posterior_
        J = np.stack([posterior.mean_gradient(i, Z) for i in range(self.n_outputs)], axis=1)
        J *= self.y_scale_[None, :, None] / self.x_scale_[None, None, :]
        return J[0] if single else J

    # ------------------------------------------------------------------ persistence
    def save(self, path) -> None:
        """Write settings, data, standardisation and params to ``path`` (.npz, no pickle)."""
        self._require_fitted()
        model_file.save(self, path)

    @classmethod
    def load(cls, path) -> 'MOGP':
        """A model written by :meth:`save`; ValueError for a corrupt or foreign file."""
        return model_file.load(cls, path)
