"""Experiments in parallel (``apps.experiments.parallel``): the same runs.csv as one at a time.

The online experiment through the nodes, flown serially in this process, in a spawn-context
process pool (``--jobs 2``) and on a Dask LocalCluster (``--backend dask``, the pip extra
"cluster", in requirements-dev.txt): the same runs.csv, byte for byte but for the MPC's solve
times (wall time, in two columns). Flights are short (20 s): what is
compared is the flights' independence, not learning. (``blimp experiment settings`` and
bench_soak.py hand their flights to the same ``run_flights``; each worker's start-up, ~5 s
here, is why they are not flown here as well.)
"""
import csv
import io
import os

import pytest

from blimp_learning.apps.cli import main
from blimp_learning.apps.experiments import parallel

ONLINE = ['experiment', 'online', '--seeds', '2', '--rules', 'paper', '--duration', '20']


TIMED = ('solve_ms_mean', 'solve_ms_p99')


def without_timing(data: bytes) -> list:
    """runs.csv's rows with the solve-time cells blanked (checked to be positive numbers)."""
    rows = list(csv.DictReader(io.StringIO(data.decode())))
    for row in rows:
        assert all(float(row[k]) > 0 for k in TIMED), row
        row.update({k: '' for k in TIMED})
    return rows


@pytest.fixture(scope='module')
def serial_online(tmp_path_factory):
    out = tmp_path_factory.mktemp('online_serial')
    assert main([*ONLINE, '--out', str(out)]) == 0
    return without_timing((out / 'runs.csv').read_bytes())


def test_online_with_two_jobs_writes_the_serial_runs_csv(serial_online, tmp_path, capsys):
    assert main([*ONLINE, '--jobs', '2', '--out', str(tmp_path)]) == 0
    assert without_timing((tmp_path / 'runs.csv').read_bytes()) == serial_online
    err = capsys.readouterr().err
    assert '[1/2] seed' in err and '[2/2] seed' in err     # a progress line per finished flight


def test_online_on_a_dask_local_cluster_writes_the_serial_runs_csv(serial_online, tmp_path):
    pytest.importorskip('dask.distributed',
                        reason='the cluster extra: pip install -r requirements-cluster.txt')
    assert main([*ONLINE, '--jobs', '2', '--backend', 'dask', '--out', str(tmp_path)]) == 0
    assert without_timing((tmp_path / 'runs.csv').read_bytes()) == serial_online


def _domain(_):
    return int(os.environ['ROS_DOMAIN_ID'])


def test_each_flight_runs_on_its_own_domain_and_the_callers_is_restored(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '7')
    got = parallel.run_flights(_domain, [(k,) for k in range(3)], jobs=1, progress=open(os.devnull, 'w'))
    assert [result for result, _, _ in got] == [8, 9, 10]
    assert os.environ['ROS_DOMAIN_ID'] == '7'
    assert parallel.flight_domain(parallel.DOMAINS - 1, base=0) == 0   # wraps inside the valid ids


def test_bad_jobs_and_a_scheduler_without_dask_are_refused():
    with pytest.raises(ValueError, match='--jobs'):
        parallel.run_flights(_domain, [(0,)], jobs=0)
    with pytest.raises(ValueError, match='--scheduler'):
        parallel.run_flights(_domain, [(0,)], scheduler='tcp://127.0.0.1:8786')
