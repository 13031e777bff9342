"""Scoring candidates for active learning: information_gain and every selection rule, beside peers.

Run: .venv/bin/python bench/bench_active.py [--quick]. Prints a table; asserts nothing.
Setting (issue 5): 10,000 candidate state-actions of the paper blimp, a two-output MOGP with
n = 100 active points (hyperparameters fitted once), D = 3.
Target: information_gain over the 10,000 candidates ≤ 50 ms.
Peers, on the same data and in the same run: a naive loop calling ``predict`` once per candidate
(what a per-candidate implementation of Algorithm 1 step 2 costs); the textbook batch, distance
matrices (``cross_cov``) and one triangular solve for all candidates (what predict did until
session 3); and scikit-learn's
``GaussianProcessRegressor.predict(return_std=True)`` of two independent squared-exponential GPs
on the same 100 points (a vectorised single-output peer for timing; its variances are not the
MOGP's).
"""
import os
import sys
import time

import numpy as np
from scipy.linalg import solve_triangular
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

from blimp_learning.active import information_gain, select
from blimp_learning.gp import MOGP
from blimp_learning.gp.kernel import cross_cov, prior_cov
from blimp_sim.dynamics import BlimpHeave

TARGET_MS = 50.0


def best_of(f, repeat):
    """((best wall time, best process CPU time) [s] over repeat calls, the last result).

    CPU time sums every BLAS thread; on a shared machine the wall time also counts waiting.
    """
    best, best_cpu, out = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = f()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return (best, best_cpu), out


def main(argv) -> int:
    quick = '--quick' in argv
    repeat = 2 if quick else 5
    sim = BlimpHeave.paper()
    rng = np.random.default_rng(0)
    X = sim.box.sample(100, rng)
    Y = sim.transitions(X, rng=rng)
    gp = MOGP(n_outputs=2, restarts=0, noise_floor=[0.01, 0.01], max_iter=100).fit(X, Y)
    cand = sim.box.sample(10_000, rng)
    n_loop = 200 if quick else 1000      # the per-candidate loop runs on a subset, scaled to 10,000

    t_ig, gains = best_of(lambda: information_gain(gp, cand), repeat)
    rows = [('information_gain (n, m) scores', t_ig)]

    def naive():
        out = np.empty((n_loop, 2))
        for j in range(n_loop):
            _, var = gp.predict(cand[j:j + 1])
            out[j] = 0.5 * np.log1p(var[0] / gp.noise_var)
        return out
    t_loop, loop_gains = best_of(naive, 1)
    t_loop = tuple(t * len(cand) / n_loop for t in t_loop)
    agree = np.max(np.abs(loop_gains - gains[:n_loop]))

    def textbook():   # on the documented posterior state: Xt_, t_, L_, params_ (standardised)
        Z = (cand - gp.x_mean_) / gp.x_scale_
        Ks = cross_cov(gp.params_, np.tile(Z, (2, 1)), np.repeat([0, 1], len(Z)), gp.Xt_, gp.t_)
        V = solve_triangular(gp.L_, Ks.T, lower=True, check_finite=False).reshape(-1, 2, len(Z))
        var = np.diag(prior_cov(gp.params_)) - np.einsum('pin,pin->ni', V, V)
        return 0.5 * np.log1p(var * gp.y_scale_ ** 2 / gp.noise_var)
    t_book, book_gains = best_of(textbook, repeat)
    agree_book = np.max(np.abs(book_gains - gains))

    p = gp.params
    sk = []
    for i in range(2):
        kern = C(p['v'][i] ** 2 + p['w'][i] ** 2, 'fixed') * RBF(p['M'][i], 'fixed') \
            + WhiteKernel(p['noise'][i] ** 2, 'fixed')
        sk.append(GaussianProcessRegressor(kern, optimizer=None, normalize_y=False).fit(X, Y[:, i]))
    t_sk, _ = best_of(lambda: [g.predict(cand, return_std=True) for g in sk], repeat)

    for rule in ('paper', 'joint', 'alc', 'mi', 'random', 'grid'):
        t, _ = best_of(lambda r=rule: select(gp, cand, k=1, rule=r, rng=0), repeat)
        rows.append((f'select k=1, rule={rule}', t))
    for rule in ('paper', 'joint'):
        t, _ = best_of(lambda r=rule: select(gp, cand, k=4, rule=r, rng=0), max(1, repeat // 2))
        rows.append((f'select k=4 greedy, rule={rule}', t))

    print(f'bench_active: 10,000 candidates, n = {len(X)} active points, m = 2 outputs, D = 3'
          f'{" (quick)" if quick else ""}')
    rows += [(f'peer: predict() per candidate (×{len(cand) // n_loop})', t_loop),
             ('peer: distance matrices + trsm, batched', t_book),
             ('peer: sklearn predict(return_std) ×2', t_sk)]
    print(f'{"what":<40}{"wall ms":>10}{"CPU ms":>10}{"× IG (wall)":>13}{"× IG (CPU)":>12}')
    for name, (w, c) in rows:
        print(f'{name:<40}{w * 1e3:>10.1f}{c * 1e3:>10.1f}{w / t_ig[0]:>13.2f}{c / t_ig[1]:>12.2f}')
    print(f'information_gain vs the per-candidate loop: {t_loop[0] / t_ig[0]:.0f}× less wall time, '
          f'max |difference| {agree:.1e} nats; vs the textbook batch: {t_book[0] / t_ig[0]:.2f}× '
          f'(max |difference| {agree_book:.1e} nats); vs sklearn: {t_sk[0] / t_ig[0]:.2f}× (wall), '
          f'{t_sk[1] / t_ig[1]:.2f}× (CPU)')
    load = os.getloadavg()[0]
    print(f'target information_gain ≤ {TARGET_MS:.0f} ms: {t_ig[0] * 1e3:.1f} ms wall, '
          f'{t_ig[1] * 1e3:.1f} ms CPU '
          f'({"met" if t_ig[0] * 1e3 <= TARGET_MS else "MISSED"}; load average {load:.1f} on '
          f'{os.cpu_count()} CPUs)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
