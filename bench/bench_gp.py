"""MOGP fit timing beside scikit-learn's independent GPs, and next- vs delta-target learning curves.

Run: .venv/bin/python bench/bench_gp.py [--quick]. Prints tables; asserts nothing.
Targets: cold fit at n=100 ≤ 1.0 × sklearn; warm refit after adding 4 points ≤ 20 ms;
one LML + gradient evaluation at n=100 ≤ 2 ms.
"""
import sys
import time
import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

from blimp_learning.gp import MOGP, DynamicsModel
from blimp_learning.gp.likelihood import MarginalLikelihood

warnings.simplefilter('ignore', ConvergenceWarning)
RESTARTS = 2
DT = 0.2


def heave_step(s, a):
    """Paper-preset heave (m = 1 kg, F = 10 a − 0.5|ḣ|ḣ − 0.05 ḣ), one RK4 step of 0.2 s."""
    def rhs(s):
        hd = s[..., 1]
        return np.stack([hd, 10.0 * a - 0.5 * np.abs(hd) * hd - 0.05 * hd], axis=-1)
    k1 = rhs(s)
    k2 = rhs(s + 0.5 * DT * k1)
    k3 = rhs(s + 0.5 * DT * k2)
    k4 = rhs(s + DT * k3)
    return s + DT / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def blimp_data(rng, n, noise=0.01):
    S = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-1, 1, n)])
    A = rng.uniform(-1, 1, n)
    S_next = heave_step(S, A) + noise * rng.normal(size=S.shape)
    return S, A, S_next


def synthetic(rng, n, m, D):
    X = rng.uniform(-1, 1, (n, D))
    W = rng.normal(size=(D, m))
    Y = np.sin(2 * X @ W) + 0.3 * (X ** 2).sum(1, keepdims=True) + 0.01 * rng.normal(size=(n, m))
    return X, Y


def sklearn_fit(X, Y):
    t0 = time.perf_counter()
    for i in range(Y.shape[1]):
        kernel = C() * RBF(np.ones(X.shape[1])) + WhiteKernel()
        GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=RESTARTS,
                                 random_state=0).fit(X, Y[:, i])
    return time.perf_counter() - t0


def timed(f, repeat=1):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def fit_table(sizes):
    print(f'{"case":<22}{"MOGP cold":>11}{"evals":>7}{"indep cold":>11}{"warm-only":>11}{"full warm":>11}'
          f'{"sklearn":>10}{"cold/sk":>9}{"indep/sk":>9}')
    for m, D, n in sizes:
        fit_case(m, D, n)


def fit_case(m, D, n):
    """One row: cold coupled and independent fits, warm refits after adding 4 rows, sklearn."""
    rng = np.random.default_rng(n)
    if (m, D) == (2, 3):
        S, A, S_next = blimp_data(rng, n + 4)
        X, Y = np.column_stack([S, A]), S_next - S
    else:
        X, Y = synthetic(rng, n + 4, m, D)
    model = MOGP(n_outputs=m, restarts=RESTARTS, noise_floor=0.005)
    t_cold = timed(lambda: model.fit(X[:n], Y[:n]))
    evals = model.n_evals_
    t_indep = timed(lambda: MOGP(n_outputs=m, coupled=False, restarts=RESTARTS,
                                 noise_floor=0.005).fit(X[:n], Y[:n]))
    model.add(X[n:], Y[n:])
    snap = model.params
    t_warm = timed(lambda: model.fit(X, Y, params=snap, warm_only=True), 3)
    t_full = timed(lambda: model.fit(X, Y, params=snap))
    t_sk = sklearn_fit(X[:n], Y[:n])
    print(f'{f"m={m} D={D} n={n}":<22}{t_cold:>10.3f}s{evals:>7}{t_indep:>10.3f}s{t_warm * 1e3:>9.1f}ms'
          f'{t_full:>10.3f}s{t_sk:>9.3f}s{t_cold / t_sk:>9.2f}{t_indep / t_sk:>9.2f}')


def eval_timing():
    rng = np.random.default_rng(0)
    S, A, S_next = blimp_data(rng, 100)
    X = np.column_stack([S, A])
    Z = (X - X.mean(0)) / X.std(0)
    t = np.repeat([0, 1], 100)
    y = np.concatenate([(S_next - S)[:, 0], (S_next - S)[:, 1]])
    y = (y - y.mean()) / y.std()
    ml = MarginalLikelihood(np.vstack([Z, Z]), t, y, 2, True)
    theta = np.zeros(ml.layout.size)
    reps = 200
    ml(theta, True)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            ml(theta, True)
        times.append((time.perf_counter() - t0) / reps)
    print(f'one LML + gradient, m=2 D=3 n=100 per output (K 200x200): {min(times) * 1e3:.2f} ms '
          f'(median of 5 runs {np.median(times) * 1e3:.2f} ms)')
    model = MOGP(noise_floor=0.005).fit(X, S_next - S)
    cand = rng.uniform(-1, 1, (1000, 3)) * [5, 1, 1]
    t_pred = timed(lambda: model.predict(cand, full_cov=True), 5)
    t_jac = timed(lambda: model.jacobian(cand[0]), 20)
    t0 = time.perf_counter()
    model.add(cand[:4], np.full((4, 2), 0.1))
    t_add = time.perf_counter() - t0
    print(f'predict full_cov at 1000 candidates: {t_pred * 1e3:.1f} ms; jacobian at one point: '
          f'{t_jac * 1e3:.2f} ms; add 4 rows: {t_add * 1e3:.2f} ms')


def learning_curves(seeds, sizes):
    print(f'\nnext vs delta targets, random points, paper blimp, noise 0.01, {len(seeds)} seeds; '
          'RMSE of s\' on 500 test points (h\', ḣ\') ×1e-3, mean over seeds')
    print(f'{"n":>5}{"next h":>9}{"next hd":>9}{"delta h":>9}{"delta hd":>9}{"delta/next h":>14}{"hd":>7}')
    for n in sizes:
        err = {'next': [], 'delta': []}
        for seed in seeds:
            rng = np.random.default_rng(1000 + seed)
            S, A, S_next = blimp_data(rng, n)
            St, At, _ = blimp_data(rng, 500)
            truth = heave_step(St, At)
            for target in err:
                model = DynamicsModel(target=target, noise_floor=0.005, seed=seed).fit(S, A, S_next)
                err[target].append(np.sqrt(np.mean((model.predict(St, At)[0] - truth) ** 2, axis=0)))
        nx, dl = np.mean(err['next'], 0) * 1e3, np.mean(err['delta'], 0) * 1e3
        print(f'{n:>5}{nx[0]:>9.3f}{nx[1]:>9.3f}{dl[0]:>9.3f}{dl[1]:>9.3f}{dl[0] / nx[0]:>14.2f}'
              f'{dl[1] / nx[1]:>7.2f}')


def main():
    quick = '--quick' in sys.argv
    eval_timing()
    sizes = [(2, 3, 56), (2, 3, 100)] if quick else [(2, 3, 56), (2, 3, 100), (2, 3, 200), (2, 3, 400),
                                                     (4, 5, 200)]
    fit_table(sizes)
    learning_curves(range(3) if quick else range(8), [8, 16, 32, 56, 100])


if __name__ == '__main__':
    main()
