"""The core without ROS: it imports, and `blimp eval` runs, with rclpy and every message package refused.

Also: the bag decoders agree with rosbags' own deserialisation on every message of the sample
bags, and a command with data_offset ≠ 0 reads the same live and offline.
"""
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from test_replay_learner import sample

from blimp_learning.bag import decode
from blimp_learning.bag.reader import open_bag, read_run
from blimp_learning.bag.writer import TYPESTORE, BagWriter
from blimp_learning.contract import CLOCK, COMMAND, CONTRACT, DIAGNOSTICS, JACOBIANS, STATE, TARGET
from blimp_learning.ros import msgs

# A meta-path finder that refuses rclpy, the rosidl runtime and every message package
# (``*_msgs``, ``*_interfaces``), as on a laptop that has only requirements.txt.
BLOCK = textwrap.dedent('''
    import sys

    class RefuseROS:
        @staticmethod
        def refused(name):
            top = name.split('.')[0]
            return (top in ('rclpy', 'rpyutils') or top.startswith('rosidl')
                    or top.endswith(('_msgs', '_interfaces')))

        def find_spec(self, name, path=None, target=None):
            if self.refused(name):
                raise ImportError(f'{name} refused: no ROS here')
            return None

    sys.meta_path.insert(0, RefuseROS())
    for probe in ('rclpy', 'std_msgs.msg', 'nav_msgs', 'builtin_interfaces'):
        try:
            __import__(probe)
        except ImportError:
            pass
        else:
            raise SystemExit(f'{probe} was not refused')
''')

ROOT = Path(__file__).resolve().parents[1]
#: The ROS shell and the apps on top of it; everything else is the core (docs/architecture.md §1).
NOT_CORE = ('blimp_learning.ros', 'blimp_learning.apps')


def modules(package: str) -> list:
    """Every module of ``package`` (a top-level package of the repository), dotted."""
    return sorted('.'.join(p.relative_to(ROOT).with_suffix('').parts).removesuffix('.__init__')
                  for p in (ROOT / package).rglob('*.py'))


CORE = [m for m in modules('blimp_learning') + modules('blimp_sim') if not m.startswith(NOT_CORE)]


def without_ros(code: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', BLOCK + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=timeout)


def test_the_whole_core_imports_with_ros_refused():
    proc = without_ros(f'''
        import importlib
        for name in {CORE!r}:
            importlib.import_module(name)
        loaded = sorted(m for m in sys.modules if RefuseROS.refused(m))
        print('ros modules loaded:', loaded)
    ''')
    assert proc.returncode == 0, proc.stderr
    assert 'ros modules loaded: []' in proc.stdout


def test_blimp_eval_runs_on_a_sample_bag_with_ros_refused(tmp_path):
    proc = without_ros(f'''
        from blimp_learning.apps.cli import main
        raise SystemExit(main(['eval', {str(sample('sim_ig'))!r}, '--out', {str(tmp_path)!r}, '--no-plot']))
    ''', timeout=300)
    assert proc.returncode == 0, proc.stderr
    reproduced = re.search(r'(\d+) of (\d+) recorded targets reproduced', proc.stdout)
    assert reproduced and reproduced.group(1) == reproduced.group(2) and int(reproduced.group(1)) > 10
    assert (tmp_path / 'sim_ig_eval.csv').is_file()


def _stamp(m) -> float:
    return m.sec + m.nanosec * 1e-9


def test_decoders_match_rosbags_on_every_message_of_the_sample_bags():
    for name in ('sim_ig', 'sim_random'):
        bag = open_bag(sample(name))
        run = read_run(bag)
        ref = {topic: [TYPESTORE.deserialize_cdr(d, CONTRACT[topic].msgtype) for d in bag.raw(topic)[1]]
               for topic in (STATE, COMMAND, TARGET, JACOBIANS, DIAGNOSTICS, CLOCK)}
        assert run.rejected == {}, name
        states = ref[STATE]
        assert len(states) == len(run.states.t) > 100
        np.testing.assert_array_equal(run.states.stamp, [_stamp(m.header.stamp) for m in states])
        np.testing.assert_array_equal(run.states.h, [m.pose.pose.position.z for m in states])
        np.testing.assert_array_equal(run.states.hdot, [m.twist.twist.linear.z for m in states])
        np.testing.assert_array_equal(run.commands.a, [m.data[m.layout.data_offset:] for m in ref[COMMAND]])
        targets = np.array([m.data for m in ref[TARGET]])
        assert len(targets) == len(run.targets.t) > 10
        np.testing.assert_array_equal(run.targets.model_seq, targets[:, 2])
        x_star = np.column_stack([run.targets.s_star, run.targets.a_star])
        np.testing.assert_array_equal(x_star, targets[:, 3:])
        jac = np.array([m.data for m in ref[JACOBIANS]])
        assert len(jac) == len(run.jacobians.t)
        np.testing.assert_array_equal(run.jacobians.dt, jac[:, 3])
        # The learner publishes the action's ends: the braking after dt, two more columns.
        assert {m.layout.data_offset for m in ref[JACOBIANS]} == {6}
        M = jac[:, 6:].reshape(-1, 2, 6)
        np.testing.assert_array_equal(run.jacobians.A, M[:, :, :2])
        np.testing.assert_array_equal(run.jacobians.B, M[:, :, 2:3])
        np.testing.assert_array_equal(run.jacobians.f, M[:, :, 3])
        np.testing.assert_array_equal(run.jacobians.f_ends, M[:, :, 4:].transpose(0, 2, 1))
        np.testing.assert_array_equal(run.jacobians.braking, jac[:, 4:6])
        assert len(run.diagnostics.t) == sum(len(m.status) for m in ref[DIAGNOSTICS])
        assert run.diagnostics.values == [{kv.key: kv.value for kv in st.values}
                                          for m in ref[DIAGNOSTICS] for st in m.status]
        np.testing.assert_array_equal(run.clock[:, 1], [_stamp(m.clock) for m in ref[CLOCK]])


def test_a_command_with_a_data_offset_reads_the_same_live_and_offline(tmp_path):
    cmd = Float64MultiArray(data=[9.0, 9.0, 0.3])
    cmd.layout.data_offset = 2
    cmd.layout.dim = [MultiArrayDimension(label='motor', size=1, stride=1)]
    assert msgs.command_from_msg(cmd).tolist() == [0.3]          # as the sim and the learner read it
    plain = msgs.command_to_msg([0.1])
    topics = [CONTRACT[STATE], CONTRACT[COMMAND]]
    with BagWriter(tmp_path / 'b', topics) as w:
        for k in range(4):
            w.write(STATE, k * 250_000_000, serialize_message(msgs.state_to_msg(0.25 * k, [0.0, 0.0])))
            w.write(COMMAND, k * 250_000_000 + 1, serialize_message(cmd if k % 2 else plain))
    bag = open_bag(tmp_path / 'b')
    run = read_run(bag)
    assert run.rejected == {}
    assert run.commands.a[:, 0].tolist() == [0.1, 0.3, 0.1, 0.3]
    offline = [decode.command_of(bag.decode(m)).tolist() for m in bag.messages([COMMAND])]
    assert offline == [[0.1], [0.3], [0.1], [0.3]]
