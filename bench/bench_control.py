"""The MPC's cost per period beside the LQR tracker's, and both on the blimp's closed loop.

BlimpHeave.realistic (noise on), three flights of 80 targets, one after another from where the
last left the blimp, each given up to 40 periods (10 s); the model at each target is the plant's
own linearisation there (the learner at its best). Per controller: targets reached, reached
without passing |h| = 1.1 m (the wall) on the way, max |h|, periods past the wall, and the cost
of ``command`` per period: wall time (perf_counter, what the period sees) and this thread's CPU
time (thread_time: the cost without the other processes on a shared machine). The LQR tracker
shadows every MPC period on the same state, so both are timed under the same load.

Run: .venv/bin/python bench/bench_control.py
"""
import time

import numpy as np

from blimp_learning.control.lqr import LQRTracker
from blimp_learning.control.mpc import MPCTracker
from blimp_learning.control.mpc_params import MPCParams
from blimp_learning.control.qp import time_summary
from blimp_sim.dynamics import BlimpHeave

WALL, PERIODS, N_TARGETS, SEEDS = 1.1, 40, 80, (0, 1, 2)


def linearisation(model, s_star, a_star, eps=1e-5):
    """(A, B, f*) of the noise-free plant at x*, its motor settled on a*."""
    def f(s, a):
        return model.transitions(np.concatenate([s, a])[None], noise_free=True)[0]
    f0 = f(s_star, a_star)
    A = np.column_stack([(f(s_star + eps * e, a_star) - f0) / eps for e in np.eye(2)])
    return A, ((f(s_star, a_star + eps) - f0) / eps).reshape(2, 1), f0


def targets(n, seed=0):
    """Targets in the box: h* in ±0.95 m, ḣ* in [−0.45, 0.55] m/s (the plant sinks at most 0.51), a* in ±1."""
    rng = np.random.default_rng(seed)
    return [(np.array([rng.uniform(-0.95, 0.95), rng.uniform(-0.45, 0.55)]), np.array([rng.uniform(-1, 1)]))
            for _ in range(n)]


def fly(tracker, shadow=None, seeds=SEEDS):
    out = dict(reached=0, safe_reached=0, h_max=0.0, past_wall=0, periods=0, times=[], cpu=[],
               shadow_times=[], shadow_cpu=[])
    for seed in seeds:
        model = BlimpHeave.realistic()
        rng = np.random.default_rng(100 + seed)
        full = model.full_state(np.zeros(2), 0.0)
        for s_star, a_star in targets(N_TARGETS, seed):
            model_x = linearisation(model, s_star, a_star)
            tracker.set_model(*model_x, s_star, a_star)
            if shadow is not None:
                shadow.set_model(*model_x, s_star, a_star)
            inside = True
            for _ in range(PERIODS):
                s = full[:2]
                t0, c0 = time.perf_counter(), time.thread_time()
                a, reached = tracker.command(s)
                out['times'].append(time.perf_counter() - t0)
                out['cpu'].append(time.thread_time() - c0)
                if shadow is not None:
                    t0, c0 = time.perf_counter(), time.thread_time()
                    shadow.command(s)
                    out['shadow_times'].append(time.perf_counter() - t0)
                    out['shadow_cpu'].append(time.thread_time() - c0)
                if reached:
                    out['reached'] += 1
                    out['safe_reached'] += inside
                    break
                full = model.step(full, a, rng=rng)
                out['periods'] += 1
                out['h_max'] = max(out['h_max'], abs(full[0]))
                out['past_wall'] += abs(full[0]) > WALL
                inside = inside and abs(full[0]) <= WALL
    return out


def ms(times):
    mean, p99 = time_summary(times)
    return mean * 1e3, p99 * 1e3, max(times) * 1e3


def main():
    n = N_TARGETS * len(SEEDS)
    print(f'closed loop, BlimpHeave.realistic, {len(SEEDS)} x {N_TARGETS} targets (up to {PERIODS} periods '
          f'each), the plant\'s linearisation at each target; wall |h| = {WALL} m')
    print(f'{"controller":28s} reached  in-wall  max|h|  past wall   iters   command ms: wall mean  p99   max'
          f'   CPU mean  p99 | LQR CPU mean  p99 | MPC/LQR CPU mean  p99')
    for name, params in (('MPC arrival', MPCParams()),
                         ('MPC every_step', MPCParams(reference='every_step')),
                         ('MPC arrival, no warm start', MPCParams(warm_start=False)),
                         ('MPC arrival, no motor lag', MPCParams(motor_lag=0.0))):
        tr = MPCTracker(params)
        r = fly(tr, shadow=LQRTracker(np.diag([10.0, 1.0]), np.eye(1), (0.05, 0.05)))
        mean, p99, worst = ms(r['times'])
        c_mean, c_p99, _ = ms(r['cpu'])
        lq_mean, lq_p99, _ = ms(r['shadow_cpu'])
        failures = {k: v for k, v in tr.counts.items() if k != 'solved'}
        print(f'{name:28s} {r["reached"]:3d}/{n}  {r["safe_reached"]:3d}     {r["h_max"]:5.2f}  '
              f'{r["past_wall"]:4d}/{r["periods"]:4d}  {np.mean(tr.iterations):5.0f}  '
              f'{mean:20.2f} {p99:5.2f} {worst:5.1f}  {c_mean:8.2f} {c_p99:5.2f} | '
              f'{lq_mean:12.3f} {lq_p99:5.3f} | {c_mean / lq_mean:13.0f}x {c_p99 / lq_p99:3.0f}x  '
              f'{failures or ""}')
    r = fly(LQRTracker(np.diag([10.0, 1.0]), np.eye(1), (0.05, 0.05)))
    mean, p99, worst = ms(r['times'])
    c_mean, c_p99, _ = ms(r['cpu'])
    print(f'{"LQRTracker (run-up)":28s} {r["reached"]:3d}/{n}  {r["safe_reached"]:3d}     {r["h_max"]:5.2f}  '
          f'{r["past_wall"]:4d}/{r["periods"]:4d}      -  {mean:20.2f} {p99:5.2f} {worst:5.1f}  '
          f'{c_mean:8.2f} {c_p99:5.2f}')


if __name__ == '__main__':
    main()
