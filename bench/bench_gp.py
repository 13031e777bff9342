"""MOGP fit timing beside scikit-learn's independent GPs, and next- vs delta-target learning curves.

Run: .venv/bin/python bench/bench_gp.py [--quick] [--blas-threads N]. Prints tables; asserts nothing.
Targets: cold fit at n=100 ≤ 1.0 × sklearn; warm refit after adding 4 points ≤ 20 ms;
one LML + gradient evaluation at n=100 ≤ 2 ms.

Times are medians over repeats; each ratio divides medians measured in this run, on the same
data. --blas-threads N limits BLAS threads for both peers (threadpoolctl): on a loaded 2-core
machine OpenBLAS's own 2 threads slowed a 200×200 Cholesky ~10× (both peers suffer).
"""
import sys
import time
import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C
from threadpoolctl import threadpool_info, threadpool_limits

from blimp_learning.evaluation.metrics import rms_error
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


def sklearn_fit(X, Y, restarts=RESTARTS):
    """Independent sklearn GPs, one per output (same kernel family as coupled=False)."""
    t0 = time.perf_counter()
    for i in range(Y.shape[1]):
        kernel = C() * RBF(np.ones(X.shape[1])) + WhiteKernel()
        GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=restarts,
                                 random_state=0).fit(X, Y[:, i])
    return time.perf_counter() - t0


def timed(f, repeat=1, cpu=False):
    """Median wall time of f() over repeat calls; with cpu, (wall, process CPU time) medians."""
    times, cpus = [], []
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return (float(np.median(times)), float(np.median(cpus))) if cpu else float(np.median(times))


def fit_table(sizes, repeat):
    print(f'\nfit times, median of {repeat} (1 for K > 500 rows); r = restarts (MOGP restarts=r, '
          'sklearn n_restarts_optimizer=r); MOGP default r=2, sklearn default r=0; ratios are MOGP/sklearn '
          'wall times, "cpu r=2" the same ratio in process CPU time; warm-only: after adding 4 rows, '
          'median of 5, wall and CPU')
    print(f'{"case":<18}{"MOGP r=2":>10}{"evals":>7}{"sk r=2":>9}{"ratio":>7}{"MOGP r=0":>10}{"sk r=0":>9}'
          f'{"ratio":>7}{"def/def":>8}{"indep r=2":>10}{"ratio":>7}{"cpu r=2":>8}{"warm-only":>11}'
          f'{"cpu":>11}{"evals":>6}{"full warm":>10}')
    for m, D, n in sizes:
        fit_case(m, D, n, repeat if m * n <= 500 else 1)


def round_robin(fns: dict, repeat: int) -> dict:
    """Median wall and CPU time per named function, interleaved so load drift hits all alike."""
    times = {k: [] for k in fns}
    for _ in range(repeat):
        for k, f in fns.items():
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            times[k].append((time.perf_counter() - t0, time.process_time() - c0))
    return {k: float(np.median([w for w, _ in v])) for k, v in times.items()} | \
        {k + '_cpu': float(np.median([c for _, c in v])) for k, v in times.items()}


def fit_case(m, D, n, repeat):
    """One row: cold coupled (r=2, r=0) and independent fits, sklearn r=2 and r=0, warm refits."""
    rng = np.random.default_rng(n)
    if (m, D) == (2, 3):
        S, A, S_next = blimp_data(rng, n + 4)
        X, Y = np.column_stack([S, A]), S_next - S
    else:
        X, Y = synthetic(rng, n + 4, m, D)
    fitted = []

    def cold(restarts, coupled=True):
        gp = MOGP(n_outputs=m, coupled=coupled, restarts=restarts, noise_floor=0.005)
        fitted.append(gp.fit(X[:n], Y[:n]))
    t = round_robin({'cold': lambda: cold(RESTARTS), 'sk': lambda: sklearn_fit(X[:n], Y[:n]),
                     'cold0': lambda: cold(0), 'sk0': lambda: sklearn_fit(X[:n], Y[:n], 0),
                     'indep': lambda: cold(RESTARTS, False)}, repeat)
    model = fitted[0]
    evals = model.n_evals_
    model.add(X[n:], Y[n:])
    snap = model.params
    t_warm, c_warm = timed(lambda: model.fit(X, Y, params=snap, warm_only=True), 5, cpu=True)
    warm_evals = model.n_evals_
    t_full = timed(lambda: model.fit(X, Y, params=snap))
    print(f'{f"m={m} D={D} n={n}":<18}{t["cold"]:>9.3f}s{evals:>7}{t["sk"]:>8.3f}s{t["cold"] / t["sk"]:>7.2f}'
          f'{t["cold0"]:>9.3f}s{t["sk0"]:>8.3f}s{t["cold0"] / t["sk0"]:>7.2f}{t["cold"] / t["sk0"]:>8.2f}'
          f'{t["indep"]:>9.3f}s{t["indep"] / t["sk"]:>7.2f}{t["cold_cpu"] / t["sk_cpu"]:>8.2f}'
          f'{t_warm * 1e3:>9.1f}ms{c_warm * 1e3:>9.1f}ms{warm_evals:>6}{t_full:>9.3f}s', flush=True)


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
    times, cpus = [], []
    for _ in range(5):
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(reps):
            ml(theta, True)
        times.append((time.perf_counter() - t0) / reps)
        cpus.append((time.process_time() - c0) / reps)
    print(f'one LML + gradient, m=2 D=3 n=100 per output (K 200x200): median of 5 runs '
          f'{np.median(times) * 1e3:.2f} ms wall (best {min(times) * 1e3:.2f} ms), '
          f'{np.median(cpus) * 1e3:.2f} ms CPU')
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
                model = DynamicsModel(output=target, noise_floor=0.005, seed=seed).fit(S, A, S_next)
                err[target].append(rms_error(model.predict(St, At)[0], truth))
        nx, dl = np.mean(err['next'], 0) * 1e3, np.mean(err['delta'], 0) * 1e3
        print(f'{n:>5}{nx[0]:>9.3f}{nx[1]:>9.3f}{dl[0]:>9.3f}{dl[1]:>9.3f}{dl[0] / nx[0]:>14.2f}'
              f'{dl[1] / nx[1]:>7.2f}')


def main():
    quick = '--quick' in sys.argv
    limit = None
    if '--blas-threads' in sys.argv:
        limit = threadpool_limits(int(sys.argv[sys.argv.index('--blas-threads') + 1]), user_api='blas')
    print('BLAS:', ', '.join(f'{i["internal_api"]} {i["num_threads"]} threads' for i in threadpool_info()
                             if i['user_api'] == 'blas'))
    eval_timing()
    sizes = [(2, 3, 56), (2, 3, 100)] if quick else [(2, 3, 56), (2, 3, 100), (2, 3, 200), (2, 3, 400),
                                                     (4, 5, 200)]
    fit_table(sizes, 3)
    learning_curves(range(3) if quick else range(8), [8, 16, 32, 56, 100])
    del limit


if __name__ == '__main__':
    main()
