"""The package house: metadata, lint, the CLI, and one message over real DDS."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_package_xml_is_valid_format_3():
    from catkin_pkg.package import parse_package
    pkg = parse_package(str(ROOT / 'package.xml'))
    pkg.validate()
    assert pkg.name == 'blimp_learning'
    assert pkg.package_format == 3
    assert pkg.get_build_type() == 'ament_python'
    exec_names = {d.name for d in pkg.exec_depends}
    assert {'rclpy', 'std_msgs', 'nav_msgs', 'diagnostic_msgs', 'rosgraph_msgs'} <= exec_names
    assert pkg.licenses == ['Apache-2.0']
    license_text = (ROOT / 'LICENSE').read_text()
    assert 'Apache License' in license_text and 'Version 2.0, January 2004' in license_text


def test_setup_names_match_package_and_marker():
    text = (ROOT / 'setup.py').read_text()
    assert "package_name = 'blimp_learning'" in text
    assert (ROOT / 'resource' / 'blimp_learning').is_file()


def test_entry_points_are_installed():
    from importlib.metadata import entry_points
    names = {ep.name for ep in entry_points(group='console_scripts')}
    assert {'blimp', 'blimp_sim_node', 'blimp_learner_node', 'blimp_controller_node',
            'blimp_recorder_node'} <= names


def test_lint_is_clean():
    proc = subprocess.run([sys.executable, '-m', 'ruff', 'check', str(ROOT)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.parametrize('argv', [['no-such-command'], []])
def test_cli_rejects_unknown_commands_without_traceback(argv):
    proc = subprocess.run([sys.executable, '-m', 'blimp_learning.apps.cli', *argv],
                          capture_output=True, text=True)
    assert proc.returncode != 0
    assert 'Traceback' not in proc.stderr


def test_string_over_dds_in_process(graph):
    from rclpy.node import Node
    from std_msgs.msg import String
    talker = graph.add(Node('talker', context=graph.context))
    listener = graph.add(Node('listener', context=graph.context))
    received = []
    listener.create_subscription(String, 'chatter', lambda m: received.append(m.data), 10)
    pub = talker.create_publisher(String, 'chatter', 10)
    assert graph.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
    pub.publish(String(data='hello blimp'))
    assert graph.spin_until(lambda: received, 10.0)
    assert received == ['hello blimp']


@pytest.mark.parametrize('first, env, expected', [
    ('import blimp_learning, numpy, scipy.linalg', {}, 1),
    ('import numpy, scipy.linalg, blimp_learning', {}, 1),
    ('import blimp_learning, numpy, scipy.linalg', {'OPENBLAS_NUM_THREADS': '2'}, 2),
])
def test_blas_runs_one_thread_unless_the_user_chose(first, env, expected):
    code = (f'{first}\nfrom threadpoolctl import threadpool_info\n'
            "print(max(i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'))")
    clean = {k: v for k, v in os.environ.items()
             if k not in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS', 'BLIMP_BLAS_THREADS')}
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env={**clean, **env}, check=True)
    assert int(done.stdout) == min(expected, os.cpu_count())
