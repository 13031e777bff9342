"""Cluster engines for `blimp experiment --backend`: Dask distributed vs Ray vs the local pool.

Import, a local cluster of 2 single-CPU workers, the online experiment's 4 flights (seeds 0-1 x
paper, random) of DURATION s each, shut down; each engine's wall times and the flights' first
rows (equal to the serial run's). Neither engine is a dependency: install the one measured
beside the venv (pip install --target DIR dask distributed | ray) and put DIR on PYTHONPATH.
Results: docs/results/bench/cluster_engines.txt.
Run: .venv/bin/python bench/bench_engines.py [dask|ray|pool] [DURATION]   (default: pool, 30)
"""
import os
import sys
import time


def main(engine: str, duration: float) -> None:
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    from blimp_learning.apps.experiments.online import run_once
    from blimp_learning.apps.experiments.parallel import run_flight, run_flights
    from blimp_learning.share import config_dir
    tasks = [(s, r, duration, config_dir()) for s in range(2) for r in ('paper', 'random')]
    calls = [(run_once, t, 10 + i, False) for i, t in enumerate(tasks)]
    t0 = time.perf_counter()
    if engine == 'dask':
        from dask.distributed import Client, LocalCluster
        t1 = time.perf_counter()
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        t2 = time.perf_counter()
        res = client.gather([client.submit(run_flight, *c, pure=False) for c in calls])
        t3 = time.perf_counter()
        client.close()
        cluster.close()
    elif engine == 'ray':
        import ray
        t1 = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(num_cpus=1)(run_flight)
        t2 = time.perf_counter()
        res = ray.get([remote.remote(*c) for c in calls])
        t3 = time.perf_counter()
        ray.shutdown()
    else:
        t1 = t2 = time.perf_counter()
        with open(os.devnull, 'w') as quiet:
            res = run_flights(run_once, tasks, 2, progress=quiet)
        t3 = time.perf_counter()
    t4 = time.perf_counter()
    print(f'{engine}: import {t1 - t0:.2f} s, cluster up {t2 - t1:.2f} s, 4 flights of {duration:.0f} s '
          f'{t3 - t2:.2f} s, shut down {t4 - t3:.2f} s; first rows {[r[0][0][3:5] for r in res]}')


if __name__ == '__main__':   # spawned workers import this file again
    main(sys.argv[1] if len(sys.argv) > 1 else 'pool', float(sys.argv[2]) if len(sys.argv) > 2 else 30.0)
