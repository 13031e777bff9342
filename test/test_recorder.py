"""Recorder: an in-process recorded run read back by rosbags and mcap, crash cases in a subprocess."""
import errno
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from entry_points import executable

from blimp_learning.bag.reader import open_bag, read_run
from blimp_learning.bag.writer import TYPESTORE, BagWriteError, BagWriter
from blimp_learning.contract import (
    CLOCK,
    COMMAND,
    CONTACT,
    CONTRACT,
    DIAGNOSTICS,
    JACOBIANS,
    MODEL_MAP,
    STATE,
    TARGET,
)
from blimp_learning.ros import msgs

#: Processes over DDS, signals and timing: run after the parallel tests, alone (Makefile `test`).
pytestmark = pytest.mark.solo

ROOT = Path(__file__).resolve().parents[1]
RECORDER = executable('blimp_recorder_node')
N_STATES = 300
DT_NS = 250_000_000


# --- helpers shared with test_replay ------------------------------------------------------

def contract_publishers(node, topics=tuple(CONTRACT), depth_min=1):
    """Publishers with the contract's own QoS (transient_local where the contract says so).

    ``depth_min``: a deeper writer history, so reliable repair can resend every sample of a
    burst to another process (keep_last 10 overwrote unacknowledged samples under load).
    """
    from blimp_learning.ros.parameters import rclpy_qos
    from blimp_learning.ros.recorder_node import message_class
    return {t: node.create_publisher(message_class(CONTRACT[t].msgtype), t,
                                     rclpy_qos(CONTRACT[t].qos, depth_min=depth_min))
            for t in topics}


def contact_msg(t_ns):
    from std_msgs.msg import Header
    msg = Header(frame_id='ceiling')
    msg.stamp.sec, msg.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return msg


def clock_msg(t_ns):
    from rosgraph_msgs.msg import Clock
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
    return msg


def diag_msg(k):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    status = DiagnosticStatus(name='blimp_learning/gp_learner', hardware_id='blimp',
                              level=DiagnosticStatus.OK,
                              values=[KeyValue(key='model_seq', value=str(k)),
                                      KeyValue(key='nll', value=f'{-1.5 * k:.3f}')])
    return DiagnosticArray(status=[status])


def state_of(k):
    return msgs.state_to_msg(k * DT_NS * 1e-9, [0.01 * k, np.sin(0.1 * k)])


def command_of(k):
    return msgs.command_to_msg(np.cos(0.05 * k))


TARGET_MSG = msgs.target_to_msg(1.5, 7, [0.4, -0.1], [0.25])
JACOBIAN_MSG = msgs.jacobians_to_msg(1.5, 7, 0.25, [[1.0, 0.25], [0.0, 0.97]], [[0.0], [0.05]], [0.41, -0.09])
MODEL_MAP_MSG = msgs.image_to_msg(1.5, np.arange(16 * 28 * 3, dtype=np.uint8).reshape(16, 28, 3))


def recorder_node(context, output_dir, **params):
    from rclpy.parameter import Parameter

    from blimp_learning.ros.recorder_node import RecorderNode
    overrides = [Parameter('output_dir', value=str(output_dir))]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return RecorderNode(context=context, parameter_overrides=overrides)


def record_run(graph, output_dir, n_states=N_STATES):
    """Publish a sim-time run of every contract topic into an in-process recorder; close it.

    Returns what was published: {topic: [(t_ns or None, message)]}.
    """
    from rclpy.node import Node

    from blimp_learning.ros.replay import spin_until_idle
    talker = graph.add(Node('talker', context=graph.context))
    pubs = contract_publishers(talker)
    # Latched before the recorder exists: only a transient_local subscription catches these.
    pubs[TARGET].publish(TARGET_MSG)
    pubs[JACOBIANS].publish(JACOBIAN_MSG)
    rec = graph.add(recorder_node(graph.context, output_dir, use_sim_time=True))
    assert graph.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 10.0)
    # DDS hands the latched history to a late joiner asynchronously.
    assert graph.spin_until(lambda: rec.received[TARGET] and rec.received[JACOBIANS], 10.0)
    sent = {TARGET: [(0, TARGET_MSG)], JACOBIANS: [(0, JACOBIAN_MSG)]}
    for k in range(n_states):
        t = (k + 1) * DT_NS
        contact = [(CONTACT, contact_msg(t))] if k % 25 == 3 else []   # before the state it ends
        loop = [(CLOCK, clock_msg(t)), *contact, (STATE, state_of(k)), (COMMAND, command_of(k))]
        for topic, msg in loop + ([(DIAGNOSTICS, diag_msg(k))] if k % 20 == 0 else []) + (
                [(MODEL_MAP, MODEL_MAP_MSG)] if k % 100 == 0 else []):
            pubs[topic].publish(msg)
            spin_until_idle(graph.executor)
            sent.setdefault(topic, []).append((t, msg))
    rec.close_bag()
    for pub in pubs.values():  # their latched messages must not reach later subscribers
        talker.destroy_publisher(pub)
    return sent


def assert_same(decoded, sent):
    """A rosbags- or mcap-decoded message equals the rclpy message that was published."""
    if hasattr(sent, 'pose'):
        assert decoded.pose.pose.position.z == sent.pose.pose.position.z
        assert decoded.twist.twist.linear.z == sent.twist.twist.linear.z
        assert decoded.header.stamp.sec == sent.header.stamp.sec
        assert decoded.header.stamp.nanosec == sent.header.stamp.nanosec
        assert decoded.header.frame_id == sent.header.frame_id
    elif hasattr(sent, 'layout'):
        assert list(decoded.data) == list(sent.data)
        assert decoded.layout.data_offset == sent.layout.data_offset
        assert [d.label for d in decoded.layout.dim] == [d.label for d in sent.layout.dim]
    elif hasattr(sent, 'encoding'):
        assert (decoded.height, decoded.width, decoded.encoding) == (sent.height, sent.width, sent.encoding)
        assert bytes(decoded.data) == bytes(sent.data)
    elif hasattr(sent, 'clock'):
        assert (decoded.clock.sec, decoded.clock.nanosec) == (sent.clock.sec, sent.clock.nanosec)
    elif hasattr(sent, 'frame_id'):   # a contact's Header
        assert (decoded.stamp.sec, decoded.stamp.nanosec, decoded.frame_id) == \
            (sent.stamp.sec, sent.stamp.nanosec, sent.frame_id)
    else:
        assert [(kv.key, kv.value) for kv in decoded.status[0].values] == \
            [(kv.key, kv.value) for kv in sent.status[0].values]


# --- in-process run -------------------------------------------------------------------------

def test_recorded_run_reads_back_with_rosbags_and_mcap(graph, tmp_path):
    bag_dir = tmp_path / 'run'
    sent = record_run(graph, bag_dir)

    from rosbags.highlevel import AnyReader
    got = {}
    with AnyReader([bag_dir], default_typestore=TYPESTORE) as reader:
        for conn, t, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert {k: len(v) for k, v in got.items()} == {k: len(v) for k, v in sent.items()}
    for topic, items in sent.items():
        for (t_sent, msg), (t_got, decoded) in zip(items, got[topic], strict=True):
            assert_same(decoded, msg)
            if topic != CLOCK:  # the recorder's clock is the /clock published just before
                assert t_got == t_sent
    assert qos[TARGET].durability.name == 'TRANSIENT_LOCAL'
    assert qos[STATE].durability.name == 'VOLATILE'

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    mcap_file = bag_dir / 'run.mcap'
    with mcap_file.open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        by_topic = {}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((message.log_time, decoded))
    assert header.profile == 'ros2'
    assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
    assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
    assert summary.statistics is not None
    assert summary.statistics.message_count == sum(len(v) for v in sent.values())
    tl = [c for c in summary.channels.values() if c.topic == JACOBIANS][0]
    assert 'transient_local' in tl.metadata['offered_qos_profiles']
    for topic, items in sent.items():
        assert len(by_topic[topic]) == len(items)
        for (_, msg), (_, decoded) in zip(items, by_topic[topic], strict=True):
            assert_same(decoded, msg)

    meta = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['run.mcap']
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert set(topics) == set(CONTRACT)
    for name, spec in CONTRACT.items():
        md = topics[name]['topic_metadata']
        assert md['type'] == spec.msgtype and md['serialization_format'] == 'cdr'
        assert topics[name]['message_count'] == len(sent[name])
        (profile,) = md['offered_qos_profiles']
        assert profile['durability'] == ('transient_local' if name in (TARGET, JACOBIANS) else 'volatile')
        assert profile['reliability'] == ('best_effort' if name == CLOCK else 'reliable')

    run = read_run(bag_dir)
    np.testing.assert_array_equal(run.states.h, [m.pose.pose.position.z for _, m in sent[STATE]])
    np.testing.assert_allclose(run.states.t, [t * 1e-9 for t, _ in sent[STATE]], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(run.commands.a[:, 0], [m.data[0] for _, m in sent[COMMAND]])
    assert run.targets.model_seq.tolist() == [7] and run.jacobians.A.shape == (1, 2, 2)
    # Jacobians without the action's ends (as bags before them were recorded) still read, with NaN ends.
    assert run.jacobians.f.tolist() == [[0.41, -0.09]] and np.isnan(run.jacobians.braking).all()
    assert run.diagnostics.series('nll')[1].tolist() == [-1.5 * k for k in range(0, N_STATES, 20)]
    assert run.recovery is None and run.rejected == {}


def test_unwritable_output_is_a_clear_error_at_start(ros_context, tmp_path):
    (tmp_path / 'plain_file').write_text('x')
    with pytest.raises(BagWriteError, match='cannot create .*plain_file') as info:
        recorder_node(ros_context, tmp_path / 'plain_file' / 'bag')
    assert '\n' not in str(info.value)
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('x')
    with pytest.raises(BagWriteError, match='not empty'):
        recorder_node(ros_context, tmp_path / 'full')


def test_write_failure_closes_the_bag_with_what_reached_the_disk(tmp_path, monkeypatch):
    from rclpy.serialization import serialize_message

    import blimp_learning.bag.writer as writer_module
    writer = BagWriter(tmp_path / 'bag', [CONTRACT[STATE]], chunk_size=10**9).open()
    for k in range(50):
        writer.write(STATE, k * DT_NS, serialize_message(state_of(k)))
    writer.flush()
    real_write = os.write

    failures = []

    def disk_full(fd, data):
        # Once: half a chunk reaches the disk, then ENOSPC; the file must be cut back.
        if failures:
            return real_write(fd, data)
        failures.append(real_write(fd, bytes(data[:len(data) // 2])))
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(writer_module.os, 'write', disk_full)
    for k in range(50, 80):
        writer.write(STATE, k * DT_NS, serialize_message(state_of(k)))
    with pytest.raises(BagWriteError, match='No space left on device.*50 messages') as info:
        writer.flush()
    assert '\n' not in str(info.value)
    assert not writer.is_open
    writer.close()  # already closed: a no-op

    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'bag'], default_typestore=TYPESTORE) as reader:
        assert sum(1 for _ in reader.messages()) == 50
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['message_count'] == 50
    bag = open_bag(tmp_path / 'bag')
    assert bag.recovery is None and len(bag) == 50


def test_persistent_write_failure_leaves_a_recoverable_file(tmp_path, monkeypatch):
    from rclpy.serialization import serialize_message

    import blimp_learning.bag.writer as writer_module
    writer = BagWriter(tmp_path / 'bag', [CONTRACT[STATE]], chunk_size=10**9).open()
    for k in range(20):
        writer.write(STATE, k * DT_NS, serialize_message(state_of(k)))
    writer.flush()

    def broken(fd, data):
        raise OSError(errno.EIO, os.strerror(errno.EIO))
    monkeypatch.setattr(writer_module.os, 'write', broken)
    writer.write(STATE, 20 * DT_NS, serialize_message(state_of(20)))
    with pytest.raises(BagWriteError, match='could not be finished.*20 messages'):
        writer.flush()
    monkeypatch.undo()
    bag = open_bag(tmp_path / 'bag')
    assert len(bag) == 20 and 'recovered 20 messages' in bag.recovery


# --- the recorder as a process ------------------------------------------------------------

def start_recorder(domain, output_dir, *params):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    argv = [RECORDER, '--ros-args', '-p', f'output_dir:={output_dir}',
            '-p', f'topics:=[{STATE},{COMMAND},{TARGET}]']
    for p in params:
        argv += ['-p', p]
    return subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def publish_acked(pubs, batches):
    """Publish ``[(topic, messages)]`` paced, then wait until the recorder acknowledged them all.

    Across processes FastDDS acknowledges with its heartbeat (about every 3 s), so one wait at
    the end, not one per message.
    """
    from rclpy.duration import Duration
    for topic, messages in batches:
        for msg in messages:
            pubs[topic].publish(msg)
            time.sleep(0.0005)
    for topic, _ in batches:
        assert pubs[topic].wait_for_all_acked(Duration(seconds=15))


def talker_matched(graph, topics=(STATE, COMMAND, TARGET)):
    from rclpy.node import Node
    talker = graph.add(Node('talker', context=graph.context))
    pubs = contract_publishers(talker, topics, depth_min=1000)
    assert graph.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 30.0)
    return pubs


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_closes_the_bag_with_every_received_message(localhost_graph, ros_domain, tmp_path, signum):
    bag_dir = tmp_path / 'bag'
    # No periodic flush, huge chunks: everything is still in memory when the signal comes.
    proc = start_recorder(ros_domain, bag_dir, 'flush_period:=0.0', 'chunk_size:=100000000')
    try:
        pubs = talker_matched(localhost_graph)
        publish_acked(pubs, [(TARGET, [TARGET_MSG]), (STATE, [state_of(k) for k in range(200)]),
                             (COMMAND, [command_of(k) for k in range(100)])])
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert 'Traceback' not in err
    assert (bag_dir / 'metadata.yaml').is_file()
    run = read_run(bag_dir)
    assert run.recovery is None
    assert run.counts[STATE] == 200 and run.counts[COMMAND] == 100 and run.counts[TARGET] == 1
    np.testing.assert_array_equal(run.states.h, [state_of(k).pose.pose.position.z for k in range(200)])
    np.testing.assert_array_equal(run.commands.a[:, 0], [command_of(k).data[0] for k in range(100)])


def test_kill_9_leaves_a_readable_prefix(localhost_graph, ros_domain, tmp_path):
    bag_dir = tmp_path / 'bag'
    proc = start_recorder(ros_domain, bag_dir, 'flush_period:=0.1')
    try:
        pubs = talker_matched(localhost_graph)
        for k in range(100):
            pubs[STATE].publish(state_of(k))
            time.sleep(0.0005)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:   # the periodic flush puts the first 100 on disk
            try:
                if open_bag(bag_dir).topics[STATE].count == 100:
                    break
            except Exception:  # noqa: BLE001 -- the file may not hold a complete chunk yet
                pass
            time.sleep(0.05)
        for k in range(100, 150):
            pubs[STATE].publish(state_of(k))
            time.sleep(0.0005)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert not (bag_dir / 'metadata.yaml').exists()
    bag = open_bag(bag_dir)
    assert bag.recovery is not None
    assert 'recovered' in bag.recovery and 'not closed' in bag.recovery
    run = read_run(bag, require=(STATE,))
    n = run.counts[STATE]
    assert 100 <= n <= 150
    np.testing.assert_array_equal(run.states.h, [state_of(k).pose.pose.position.z for k in range(n)])


def test_existing_output_fails_with_one_line_and_no_traceback(ros_domain, tmp_path):
    (tmp_path / 'old').mkdir()
    (tmp_path / 'old' / 'metadata.yaml').write_text('x')
    proc = start_recorder(ros_domain, tmp_path / 'old')
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 1
    assert 'Traceback' not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and 'not empty' in lines[0]


def test_params_file_is_accepted(ros_domain, tmp_path):
    out = tmp_path / 'from_yaml'
    params = tmp_path / 'recorder.yaml'
    text = (ROOT / 'config' / 'recorder.yaml').read_text()
    doc = yaml.safe_load(text)
    doc['/**/blimp_recorder_node']['ros__parameters']['output_dir'] = str(out)
    params.write_text(yaml.safe_dump(doc))
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([RECORDER, '--ros-args', '--params-file', str(params)], env=env,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while not (out / 'from_yaml.mcap').exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    bag = open_bag(out)
    assert set(bag.topics) == set(CONTRACT)   # the relative names, resolved at the root


# --- write failures at the node -------------------------------------------------------------

def test_node_write_failure_warns_and_closes_the_bag_with_what_it_had(graph, tmp_path, monkeypatch,
                                                                      capfd):
    """ENOSPC on one commit: the node warns, stops writing, and the bag is closed and readable."""
    from rclpy.node import Node

    import blimp_learning.bag.writer as writer_module
    bag_dir = tmp_path / 'bag'
    rec = graph.add(recorder_node(graph.context, bag_dir, topics=[STATE], flush_period=0.0,
                                  chunk_size=10**9))
    talker = graph.add(Node('talker', context=graph.context))
    pub = contract_publishers(talker, (STATE,))[STATE]
    assert graph.spin_until(lambda: pub.get_subscription_count() > 0, 10)
    for k in range(40):
        pub.publish(state_of(k))
        assert graph.spin_until(lambda k=k: rec.received[STATE] == k + 1, 5)
    rec.writer.flush()                          # 40 messages committed
    real_write = os.write
    failed = []

    def disk_full(fd, data):
        if failed:
            return real_write(fd, data)
        failed.append(True)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(writer_module.os, 'write', disk_full)
    for k in range(40, 60):
        pub.publish(state_of(k))
        assert graph.spin_until(lambda k=k: rec.received[STATE] == k + 1, 5)
    rec._flush()                                # the periodic flush's callback: it must not raise
    assert rec.failed and not rec.writer.is_open
    for k in range(60, 70):                     # later messages: received, not written, no exception
        pub.publish(state_of(k))
        assert graph.spin_until(lambda k=k: rec.received[STATE] == k + 1, 5)
    rec.close_bag()
    err = capfd.readouterr().err
    assert '[WARN]' in err and 'No space left on device' in err and '40 messages' in err
    bag = open_bag(bag_dir)
    assert bag.recovery is None and len(bag) == 40
    meta = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['message_count'] == 40


def test_disk_filling_up_under_a_running_recorder_process(localhost_graph, ros_domain, tmp_path):
    """A real write limit (RLIMIT_FSIZE, EFBIG like a full disk): WARN, exit 1, a readable prefix."""
    import resource

    def limit_file_size():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)     # get EFBIG instead of being killed
        resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))

    bag_dir = tmp_path / 'bag'
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_LOG_DIR=str(tmp_path / 'log'))
    proc = subprocess.Popen([RECORDER, '--ros-args', '-p', f'output_dir:={bag_dir}',
                             '-p', f'topics:=[{STATE}]', '-p', 'flush_period:=0.05',
                             '-p', 'chunk_size:=20000'],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=limit_file_size)
    try:
        pubs = talker_matched(localhost_graph, (STATE,))
        k = 0
        while proc.poll() is None and k < 5000:     # ~ 1.5 MB of states against a 150 kB limit
            pubs[STATE].publish(state_of(k))
            k += 1
            time.sleep(0.001)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 1, err
    assert 'Traceback' not in err
    assert 'File too large' in err and 'WARN' in err
    bag = open_bag(bag_dir)
    n = len(bag)
    assert 0 < n < k
    run = read_run(bag, require=(STATE,))
    np.testing.assert_array_equal(run.states.h, [state_of(i).pose.pose.position.z for i in range(n)])
    assert (bag_dir / 'bag.mcap').stat().st_size <= 150_000
    print(f'\nrecorder under a 150 kB file limit: {k} states published, {n} on disk; {err.strip()}')


def test_disk_full_at_start_is_a_clear_error(ros_domain, tmp_path):
    """No room for even the MCAP header (RLIMIT_FSIZE 0, EFBIG as from a full disk): exit 1, one line.

    (FastDDS also complains: its shared-memory segments are files under the same limit.)
    """
    import resource

    def no_room():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_LOG_DIR=str(tmp_path / 'log'))
    proc = subprocess.run([RECORDER, '--ros-args', '-p', f'output_dir:={tmp_path / "bag"}'], env=env,
                          capture_output=True, text=True, timeout=60, preexec_fn=no_room)
    assert proc.returncode == 1, proc.stderr
    ours = [line for line in proc.stderr.splitlines() if line.startswith('blimp_recorder_node:')]
    assert ours == [f'blimp_recorder_node: cannot create bag {tmp_path / "bag"}: File too large'], proc.stderr
    assert 'Traceback' not in proc.stderr
