"""The ROS way: `colcon build` of a copy of this package in a temporary workspace (a plain install,
no source tree beside the installed code), then one node and the `blimp` command run from it.

The installed package must find its config, sample bags and docs in its share directory, and
its executables are in lib/blimp_learning (where `ros2 run` looks), not on PATH.
"""
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from nav_msgs.msg import Odometry
from rclpy.node import Node

from blimp_learning.ros.parameters import STATE_QOS

ROOT = Path(__file__).resolve().parents[1]
COLCON = shutil.which('colcon') or str(Path(sys.executable).parent / 'colcon')
BUILD_PRODUCTS = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', '*.egg-info',
                                        '__pycache__', '.pytest_cache', '.ruff_cache', 'results')


def not_source(folder: str, names: list) -> set:
    """What a fresh clone lacks: build products, and the bags that runs left in bags/."""
    if Path(folder) == ROOT / 'bags':
        return {n for n in names if n not in ('samples', 'README.md')}
    return BUILD_PRODUCTS(folder, names)


def sourced_env(setup: Path) -> dict:
    """The environment after `source install/setup.bash`."""
    out = subprocess.run(['bash', '-c', f'source {setup} && env -0'], capture_output=True, check=True).stdout
    return dict(line.split('=', 1) for line in out.decode().split('\0') if '=' in line)


@pytest.mark.skipif(not Path(COLCON).is_file(),
                    reason='colcon is not installed (requirements-dev.txt installs it)')
def test_colcon_build_then_a_node_and_blimp_demo_run_from_the_install(localhost_graph, ros_domain, tmp_path):
    ws = tmp_path / 'ws'
    shutil.copytree(ROOT, ws / 'src' / 'blimp_learning', ignore=not_source)
    build = subprocess.run([COLCON, 'build'], cwd=ws, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    prefix = ws / 'install' / 'blimp_learning'
    share, lib = prefix / 'share' / 'blimp_learning', prefix / 'lib' / 'blimp_learning'
    for data in ('config/sim.yaml', 'config/learner.yaml', 'bags/samples/sim_ig/metadata.yaml',
                 'docs/driver_contract.md', 'LICENSE', 'package.xml'):
        assert (share / data).is_file(), data
    env = dict(sourced_env(ws / 'install' / 'setup.bash'), ROS_DOMAIN_ID=str(ros_domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    run_dir = tmp_path / 'elsewhere'      # not the source tree, not the workspace
    run_dir.mkdir()

    # The installed copy is the one that runs, and it finds the installed config.
    where = subprocess.run([sys.executable, '-c', 'import blimp_learning.share as s; print(s.__file__); '
                            'print(s.config_dir())'], env=env, cwd=run_dir, capture_output=True, text=True)
    code_file, config = where.stdout.split()
    assert Path(code_file).is_relative_to(prefix) and Path(config) == share / 'config', where.stderr

    # One node, from lib/blimp_learning with the installed params file: it publishes, and SIGINT stops it.
    states = []
    probe = localhost_graph.add(Node('probe', context=localhost_graph.context))
    probe.create_subscription(Odometry, '/blimp/state', states.append, STATE_QOS)
    sim = subprocess.Popen([str(lib / 'blimp_sim_node'), '--ros-args', '--params-file',
                            str(share / 'config/sim.yaml'), '-p', 'real_time_factor:=8.0'],
                           env=env, cwd=run_dir, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        got = localhost_graph.spin_until(lambda: len(states) >= 5, timeout=60.0)
        sim.send_signal(signal.SIGINT)
        out = sim.communicate(timeout=30)[0]
    finally:
        if sim.poll() is None:
            sim.kill()
    assert got and sim.returncode == 0, out[-2000:]

    # The blimp command: demo, eval of the demo's bag and of an installed sample, replay.
    def blimp(*argv, timeout=300):
        proc = subprocess.run([str(lib / 'blimp'), *map(str, argv)], env=env, cwd=run_dir,
                              capture_output=True, text=True, timeout=timeout)
        assert proc.returncode == 0, (argv, proc.stdout[-2000:], proc.stderr[-2000:])
        return proc
    demo = blimp('demo', '--duration', 20, '--output', run_dir / 'bag')
    assert 'summary: 20 simulated s' in demo.stdout and (run_dir / 'bag' / 'metadata.yaml').is_file()
    evaluated = blimp('eval', run_dir / 'bag', '--no-plot')
    assert 'learning curve' in evaluated.stdout and (run_dir / 'bag_eval.csv').is_file()
    blimp('eval', share / 'bags/samples/sim_random', '--out', run_dir, '--no-plot')
    assert (run_dir / 'sim_random_eval.csv').is_file()
    replayed = blimp('replay', run_dir / 'bag', '--wait-subscribers', 0, '--settle', 0)
    assert 'replayed' in replayed.stderr
    shown = blimp('--help').stdout
    assert all(str(share / data) in shown for data in ('config', 'bags/samples', 'docs')), shown
