"""Reader: bad input gives one clear line; decoding matches rosbags' deserializer."""
import subprocess
import sys

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from test_recorder import DT_NS, JACOBIAN_MSG, TARGET_MSG, command_of, state_of

from blimp_learning.apps.cli import main as blimp
from blimp_learning.bag.reader import BagError, open_bag, read_run
from blimp_learning.bag.writer import BagWriter
from blimp_learning.contract import CONTRACT, STATE, TARGET, TopicSpec, make_qos
from blimp_learning.ros import msgs


def write_bag(path, n=40, chunk_size=2000, topics=None, extra=()):
    topics = topics or [CONTRACT[t] for t in (STATE, '/blimp/motor_cmd', TARGET, '/blimp/learner/jacobians')]
    with BagWriter(path, topics, chunk_size=chunk_size) as w:
        for k in range(n):
            w.write(STATE, k * DT_NS, serialize_message(state_of(k)))
            w.write('/blimp/motor_cmd', k * DT_NS + 1, serialize_message(command_of(k)))
        w.write(TARGET, n * DT_NS, serialize_message(TARGET_MSG))
        w.write('/blimp/learner/jacobians', n * DT_NS, serialize_message(JACOBIAN_MSG))
        for topic, t, data in extra:
            w.write(topic, t, data)
    return path


def one_line_error(path, **kw):
    with pytest.raises(BagError) as info:
        read_run(path, **kw)
    text = str(info.value)
    assert '\n' not in text and text
    return text


def test_missing_path(tmp_path):
    assert 'no such bag' in one_line_error(tmp_path / 'nope')


def test_folder_that_is_not_a_bag(tmp_path):
    (tmp_path / 'notes.txt').write_text('hello')
    assert 'is not a bag' in one_line_error(tmp_path)


def test_broken_metadata(tmp_path):
    bag = write_bag(tmp_path / 'b')
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed')
    assert 'unreadable metadata.yaml' in one_line_error(bag)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n')
    assert "storage 'sqlite3' is not supported" in one_line_error(bag)


def test_files_that_are_not_mcap(tmp_path):
    (tmp_path / 'a.mcap').write_text('not an mcap at all')
    assert 'not an MCAP file' in one_line_error(tmp_path / 'a.mcap')
    (tmp_path / 'e.mcap').write_bytes(b'')
    assert 'is empty' in one_line_error(tmp_path / 'e.mcap')


def test_truncated_mcap_recovers_a_prefix(tmp_path, caplog):
    bag = write_bag(tmp_path / 'b', n=200)
    data = (bag / 'b.mcap').read_bytes()
    (bag / 'metadata.yaml').unlink()
    (bag / 'b.mcap').write_bytes(data[:len(data) // 2])
    run = read_run(bag)
    assert run.recovery and 'recovered' in run.recovery and 'not closed' in run.recovery
    assert 'recovered' in caplog.text
    n = len(run.states.h)
    assert 0 < n < 200
    np.testing.assert_array_equal(run.states.h, [0.01 * k for k in range(n)])
    (bag / 'b.mcap').write_bytes(data[:30])  # inside the header record
    assert 'no complete MCAP record' in one_line_error(bag)


def test_bag_without_the_expected_topics(tmp_path):
    only_clock = tmp_path / 'c'
    with BagWriter(only_clock, [CONTRACT['/clock']]):
        pass
    assert 'missing topic(s) /blimp/state, /blimp/motor_cmd' in one_line_error(only_clock)
    bag = write_bag(tmp_path / 'b', topics=list(CONTRACT.values()))
    assert 'no messages on /diagnostics' in one_line_error(bag, require=('/diagnostics',))
    run = read_run(bag)
    assert run.states.h.size == 40 and run.diagnostics.t.size == 0 and run.clock.shape == (0, 2)


def test_topic_of_the_wrong_type(tmp_path):
    from std_msgs.msg import String
    bag = tmp_path / 'w'
    with BagWriter(bag, [TopicSpec(STATE, 'std_msgs/msg/String', make_qos(10))]) as w:
        w.write(STATE, 0, serialize_message(String(data='h=1')))
    assert 'has type std_msgs/msg/String, expected nav_msgs/msg/Odometry' in one_line_error(bag)


def test_bare_mcap_and_metadata_paths_read_the_same(tmp_path):
    bag = write_bag(tmp_path / 'b')
    a, b, c = read_run(bag), read_run(bag / 'b.mcap'), read_run(bag / 'metadata.yaml')
    for other in (b, c):
        np.testing.assert_array_equal(a.states.s, other.states.s)
        np.testing.assert_array_equal(a.commands.a, other.commands.a)


def test_vectorised_decoding_matches_rosbags_and_rejects_contract_breaks(tmp_path):
    # Mixed layouts: other frame ids, a two-motor command, NaN values, a bad Jacobian dt.
    odd = msgs.state_to_msg(99.0, [1.25, -0.5])
    odd.header.frame_id, odd.child_frame_id = 'world_frame_longer', 'b'
    nan_state = msgs.state_to_msg(99.5, [np.nan, 0.0])
    bad_jac = msgs.jacobians_to_msg(2.0, 8, 0.25, np.eye(2), [[0.0], [0.05]], [0.0, 0.0])
    bad_jac.data[3] = 0.0
    extra = [(STATE, 99 * 10**9, serialize_message(odd)),
             (STATE, 100 * 10**9, serialize_message(nan_state)),
             ('/blimp/motor_cmd', 101 * 10**9, serialize_message(msgs.command_to_msg([0.1, 0.2]))),
             ('/blimp/motor_cmd', 102 * 10**9, serialize_message(msgs.command_to_msg(np.inf))),
             (TARGET, 103 * 10**9, serialize_message(msgs.target_to_msg(3.0, 9, [0.1, 0.2], [0.5]))),
             ('/blimp/learner/jacobians', 104 * 10**9, serialize_message(bad_jac))]
    bag = open_bag(write_bag(tmp_path / 'b', n=60, extra=extra))
    run = read_run(bag)
    from blimp_learning.bag.writer import TYPESTORE
    t, raw = bag.raw(STATE)
    ref = [TYPESTORE.deserialize_cdr(d, CONTRACT[STATE].msgtype) for d in raw]
    ref = [(m.pose.pose.position.z, m.twist.twist.linear.z) for m in ref
           if np.isfinite(m.pose.pose.position.z)]
    np.testing.assert_array_equal(run.states.s, np.array(ref))
    assert run.states.stamp[-1] == 99.0
    assert run.rejected == {STATE: 1, '/blimp/motor_cmd': 2, '/blimp/learner/jacobians': 1}
    assert run.commands.a.shape == (60, 1)
    assert run.targets.model_seq.tolist() == [7, 9]
    np.testing.assert_array_equal(run.targets.s_star[1], [0.1, 0.2])
    np.testing.assert_array_equal(run.jacobians.B[0], [[0.0], [0.05]])
    np.testing.assert_array_equal(run.jacobians.f[0], [0.41, -0.09])
    assert run.jacobians.dt.tolist() == [0.25]


def test_cli_replay_bad_input_is_one_line(tmp_path, capsys):
    assert blimp(['replay', str(tmp_path / 'nope')]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'no such bag' in err
    (tmp_path / 'x.mcap').write_text('junk')
    assert blimp(['replay', str(tmp_path / 'x.mcap')]) == 1
    assert 'not an MCAP file' in capsys.readouterr().err
    assert blimp(['replay', str(tmp_path), '--rate', '-1']) == 1


def test_cli_replay_bad_input_in_a_process_has_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'blimp_learning.apps.cli', 'replay', str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert 'Traceback' not in proc.stderr
    assert proc.stderr.strip().count('\n') == 0 and 'is not a bag' in proc.stderr


def test_undecodable_messages_are_rejected_not_raised(tmp_path):
    def garbled(k):
        data = serialize_message(state_of(k))
        return {5: data[:30], 7: b'\x00\x01\x00\x00' + b'\xff' * 40}.get(k, data)
    extra = [(STATE, (40 + k) * DT_NS, garbled(k)) for k in (5, 6, 7)]
    extra.append(('/blimp/motor_cmd', 41 * DT_NS, b'\x00\x01\x00\x00\x07'))
    run = read_run(write_bag(tmp_path / 'garbled', extra=extra))
    assert run.rejected == {STATE: 2, '/blimp/motor_cmd': 1}
    assert len(run.states.t) == 41 and len(run.commands.t) == 40
    assert blimp(['eval', str(tmp_path / 'garbled'), '--out', str(tmp_path / 'out'), '--no-plot']) == 0
