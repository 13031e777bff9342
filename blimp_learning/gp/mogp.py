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

from . import io as model_file
from .fit import default_length_floor, default_start, optimise, set_transform
from .kernel import check_params
from .likelihood import Layout, MarginalLikelihood
from .posterior import PREDICT_BLOCK, ExactPosterior
from .sparse import SparsePosterior
from .validation import check_inputs, check_outputs, check_training_data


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
    length_ceiling: upper bound of the length scales in data units, scalar or (D,) (inf: none);
    None means 1e3 × each input's std. Beyond an input's range the output is one smooth function
    of it: from mostly forward thrust ML carried the forward gain to a = −1 with confidence.
    amplitude_floor: lower bound of each output's own signal std w, a fraction of its std in the
    data (None: 1e-5); else data flat within the noise read certain everywhere (architecture §5).
    """

    def __init__(self, n_outputs: int = 2, normalize: bool = True, coupled: bool = True,
                 restarts: int = 2, seed: int = 0, noise_floor=None, max_iter: int = 500,
                 length_floor=None, amplitude_floor=None, length_ceiling=None):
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
        if amplitude_floor is not None and not 0 <= float(amplitude_floor) < 1:
            raise ValueError(f'amplitude_floor must be in [0, 1), got {amplitude_floor}')
        self.amplitude_floor = None if amplitude_floor is None else float(amplitude_floor)
        if length_ceiling is not None and np.any(~(np.asarray(length_ceiling, dtype=float) > 0)):
            raise ValueError(f'length_ceiling must be positive (inf: none), got {length_ceiling}')
        self.length_ceiling = length_ceiling

    _exact = None    # ExactPosterior of the last fit (add extends it while not sparse)
    sparse_ = None   # SparsePosterior of condition_sparse, or None
    generation_ = 0  # counts the changes of the posterior: a prediction memo's key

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

    default_length_floor = staticmethod(default_length_floor)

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
            set_transform(self, X, Y)
        self.X_, self.Y_ = X.copy(), Y.copy()
        Z, t, y = self._pairs(X, Y)
        self.n_evals_ = 0
        self.jitter_ = 0.0
        if optimize:
            warm = given if given is not None else previous
            p, ok, message = optimise(self, Z, t, y, None if warm is None else self._to_internal(warm),
                                            warm_only)
            if not ok:
                warnings.warn(f'MOGP fit failed ({message}); keeping the last good params',
                              RuntimeWarning, stacklevel=2)
                p = self._to_internal(previous) if previous is not None else default_start(self, D)
        else:
            start = given if given is not None else previous
            p = self._to_internal(start) if start is not None else default_start(self, D)
            ok, message = True, 'fixed params'
        self.params_ = p
        self.last_fit_ok_, self.fit_message_ = ok, message
        self._condition(Z, t, y)
        self.fit_time_ = time.perf_counter() - t0
        return self

    # ------------------------------------------------------------------ posterior
    def _condition(self, Z, t, y):
        """The exact posterior for pairs (Z, t, y) under params_ (any sparse one is dropped)."""
        exact = ExactPosterior(self.params_, Z, t, y, self.params_['noise'] ** 2 + self.jitter_)
        self.jitter_ += exact.jitter
        self._exact, self.sparse_ = exact, None
        self.generation_ += 1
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
        self.generation_ += 1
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
        self.generation_ += 1
        return self

    def _sparse_rows(self, X, Y):
        self._require_fitted()
        if self.sparse_ is None:
            raise ValueError('this MOGP has no sparse posterior: call condition_sparse first')
        self.generation_ += 1   # forget and set_inducing change it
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

    def predict_var(self, Xs, output: int) -> np.ndarray:
        """The latent variance (n,) of one output at Xs (n, D): ``predict(Xs)[1][:, output]``, cheaper."""
        self._require_fitted()
        Z = self._standardise(Xs)
        var = np.concatenate([self.posterior_.variance(output, Z[s:s + PREDICT_BLOCK])
                              for s in range(0, Z.shape[0], PREDICT_BLOCK)])
        return np.maximum(var, 0.0) * self.y_scale_[output] ** 2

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
