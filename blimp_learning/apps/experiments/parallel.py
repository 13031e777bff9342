"""Flights in parallel: a local process pool or a Dask cluster, results in submission order.

An experiment is a list of independent flights, each ``fn(*task)`` of a module-level function
(pickled by reference: the workers import this package). ``run_flights`` runs them

* serially in this process (``jobs=1``, the local backend): what the experiments always did;
* in a pool of ``jobs`` processes started with the *spawn* context (no fork of a process that
  may hold DDS threads), each flight in a worker that imported the package afresh;
* on a Dask cluster (``backend='dask'``): the scheduler at ``scheduler`` ('tcp://host:8786'),
  or a LocalCluster of ``jobs`` single-threaded worker processes when none is given. Remote
  workers need this package (and the config folder the flights read) at the same paths.

Every flight gets its own ROS domain id (``ROS_DOMAIN_ID`` = the caller's + 1 + its index,
modulo DOMAINS) set in the worker before it runs, so flights that run nodes over DDS never share
a domain, whatever their discovery range. A flight's result depends only on its task (the
seeded sim and learner), so the results equal the serial run's, flight for flight. A progress
line goes to stderr as each flight finishes.

Dask was chosen over Ray by measurement (docs/results/bench/cluster_engines.txt,
bench/bench_engines.py): on this 2-core machine its LocalCluster was up in 4-6 s where Ray's
took 16 s, the flights ran at the same speed under both, and it installs in a sixth of the space.
"""
import contextlib
import io
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Callable, List, Optional, Sequence

BACKENDS = ('local', 'dask')
DOMAINS = 230   # ROS domain ids 0..229 (Fast DDS's port arithmetic allows up to 232)


def add_arguments(parser) -> None:
    """The options every parallel experiment shares: --jobs, --backend, --scheduler."""
    parser.add_argument('--jobs', type=int, default=1,
                        help='flights at once (default 1: one after the other in this process)')
    parser.add_argument('--backend', choices=BACKENDS, default='local',
                        help='local: a process pool of --jobs; dask: a Dask cluster (pip extra "cluster")')
    parser.add_argument('--scheduler', default=None, metavar='ADDRESS',
                        help='with --backend dask: the scheduler (tcp://host:8786); default a '
                             'LocalCluster of --jobs worker processes')


def flight_domain(index: int, base: Optional[int] = None) -> int:
    """The ROS domain id of flight ``index``: the caller's ROS_DOMAIN_ID (0) + 1 + index, wrapped."""
    if base is None:
        base = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    return (base + 1 + index) % DOMAINS


def run_flight(fn: Callable, task: tuple, domain: int, capture: bool = False):
    """In a worker: ``fn(*task)`` on ROS domain ``domain``; (result, wall s, what it printed)."""
    before = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    out = io.StringIO()
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stdout(out) if capture else contextlib.nullcontext():
            result = fn(*task)
    finally:   # a serial run goes on in this process
        if before is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = before
    return result, time.perf_counter() - t0, out.getvalue()


def run_flights(fn: Callable, tasks: Sequence[tuple], jobs: int = 1, backend: str = 'local',
                scheduler: Optional[str] = None, label: Callable = None, capture: bool = False,
                fresh_process: bool = False, progress=None) -> List[tuple]:
    """(result, wall s, captured stdout) of ``fn(*task)`` for every task, in the tasks' order.

    ``label(index, result)`` is the text of task ``index``'s progress line; ``capture`` collects
    what a flight prints (for the caller to print in order) instead of interleaving the workers';
    ``fresh_process`` gives each flight a new worker process of its own (per-flight resource
    figures such as the peak RSS; local pool only). Progress goes to ``progress`` (stderr).
    """
    tasks = list(tasks)
    progress = sys.stderr if progress is None else progress
    if jobs < 1:
        raise ValueError(f'--jobs: must be at least 1, got {jobs}')
    if backend not in BACKENDS:
        raise ValueError(f'--backend: one of {BACKENDS}, got {backend!r}')
    if scheduler is not None and backend != 'dask':
        raise ValueError('--scheduler: only with --backend dask')
    label = label or (lambda i, result: f'flight {i}')
    base = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    calls = [(fn, task, flight_domain(i, base), capture) for i, task in enumerate(tasks)]
    results: list = [None] * len(tasks)
    t_start = time.perf_counter()

    def done(i: int, value) -> None:
        results[i] = value
        n = sum(r is not None for r in results)
        print(f'[{n}/{len(tasks)}] {label(i, value[0])} ({value[1]:.0f} s wall, '
              f'{time.perf_counter() - t_start:.0f} s in all)', file=progress, flush=True)

    if backend == 'dask':
        _run_dask(calls, jobs, scheduler, done)
    elif jobs == 1 and not fresh_process:
        for i, call in enumerate(calls):
            done(i, run_flight(*call))
    else:
        context = multiprocessing.get_context('spawn')
        extra = {'max_tasks_per_child': 1} if fresh_process else {}
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context, **extra) as pool:
            futures = {pool.submit(run_flight, *call): i for i, call in enumerate(calls)}
            for future in as_completed(futures):
                done(futures[future], future.result())
    return results


def _run_dask(calls: list, jobs: int, scheduler: Optional[str], done: Callable) -> None:
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise SystemExit('--backend dask needs Dask distributed: pip install "blimp_learning[cluster]" '
                         '(pinned in requirements-cluster.txt)') from None
    with contextlib.ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                                       dashboard_address=None))
            client = stack.enter_context(Client(cluster))
        else:
            client = stack.enter_context(Client(scheduler))
        futures = [client.submit(run_flight, *call, pure=False, key=f'flight-{i}-{os.getpid()}')
                   for i, call in enumerate(calls)]
        index = {future.key: i for i, future in enumerate(futures)}
        for future in dask_completed(futures):
            done(index[future.key], future.result())
