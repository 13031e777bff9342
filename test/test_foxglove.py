"""The shipped Foxglove layout names what `blimp demo` records, and `blimp demo --foxglove` serves it live."""
import asyncio
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from blimp_learning.bag.writer import TYPESTORE
from blimp_learning.contract import CONTRACT, STATE, TARGET, TARGET_OFFSET

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / 'config' / 'foxglove' / 'blimp_layout.json'
PANELS = {'Plot', 'Image', 'DiagnosticStatusPanel', 'DiagnosticSummary'}


def layout_panels(node) -> list:
    """The panel ids of a layout tree (a panel id, or a split with first and second)."""
    if isinstance(node, str):
        return [node]
    assert set(node) >= {'first', 'second', 'direction'} and node['direction'] in ('row', 'column')
    return layout_panels(node['first']) + layout_panels(node['second'])


def message_paths(config: dict) -> list:
    """Every (topic, field path) a panel's config reads: Plot series, the image, the diagnostics."""
    paths = [p['value'] for p in config.get('paths', [])]
    paths += [config[k] for k in ('topicToRender',) if k in config]
    paths += [config['imageMode']['imageTopic']] if 'imageMode' in config else []
    out = []
    for path in paths:
        topic, _, fields = re.match(r'(/[\w/]+)(\.?)(.*)', path).groups()
        out.append((topic, fields))
    return out


def field_type(msgtype: str, fields: str):
    """Walk ``a.b[3].c`` through the message definitions; (type, index or None) of the last field."""
    index = None
    for part in fields.split('.'):
        name, _, idx = part.partition('[')
        kinds = dict(TYPESTORE.fielddefs[msgtype][1])
        assert name in kinds, f'{msgtype} has no field {name!r}'
        nodetype, detail = kinds[name]
        if idx:
            index = int(idx.rstrip(']'))
            detail = detail[0]
            nodetype, detail = detail
        msgtype = detail if nodetype.name == 'NAME' else detail[0]
    return msgtype, index


def demo_recorded_topics() -> set:
    """The topics `blimp demo` records: config/recorder.yaml's, resolved at the root namespace."""
    doc = yaml.safe_load((ROOT / 'config' / 'recorder.yaml').read_text())
    topics = doc['/**/blimp_recorder_node']['ros__parameters']['topics']
    return {t if t.startswith('/') else '/' + t for t in topics}


def layout_topics() -> set:
    doc = json.loads(LAYOUT.read_text())
    return {topic for config in doc['configById'].values() for topic, _ in message_paths(config)}


def test_the_layout_is_foxglove_json_and_names_only_recorded_fields():
    doc = json.loads(LAYOUT.read_text())
    assert set(doc) >= {'configById', 'layout', 'globalVariables', 'userNodes', 'playbackConfig'}
    ids = layout_panels(doc['layout'])
    assert sorted(ids) == sorted(doc['configById'])            # every panel placed, none missing
    assert {i.split('!')[0] for i in ids} == PANELS
    topics = layout_topics()
    assert topics <= demo_recorded_topics() and topics <= set(CONTRACT)
    assert {'/blimp/state', '/blimp/motor_cmd', '/blimp/learner/target', '/blimp/learner/model_map',
            '/diagnostics'} <= topics
    for config in doc['configById'].values():
        for topic, fields in message_paths(config):
            if fields:      # a plotted value: a float64 field that exists in the topic's type
                msgtype, index = field_type(CONTRACT[topic].msgtype, fields)
                assert msgtype == 'float64', (topic, fields)
                if topic == TARGET:   # [stamp, stamp, model_seq | h*, ḣ*, a*]
                    assert TARGET_OFFSET <= index < TARGET_OFFSET + 3
    statuses = {c['selectedName'] for c in doc['configById'].values() if 'selectedName' in c}
    assert statuses == {'blimp_learning/learner', 'blimp_learning/controller'}   # ros/*_node.py names


def wait_for_line(path: Path, pattern: str, timeout: float) -> re.Match:
    """The first match of ``pattern`` in a file another process is writing (the demo's stderr)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = re.search(pattern, path.read_text())
        if found:
            return found
        time.sleep(0.1)
    raise AssertionError(f'no {pattern!r} in {path.read_text()[-2000:]}')


async def first_message(port: int, topic: str, timeout: float = 30.0):
    """Subscribe to ``topic`` on a Foxglove WebSocket server; (advertised topics, its first message)."""
    import websockets
    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'],
                                  open_timeout=timeout) as ws:
        channels = {}
        while topic not in channels:
            frame = await asyncio.wait_for(ws.recv(), timeout)
            if isinstance(frame, str) and json.loads(frame)['op'] == 'advertise':
                channels.update({c['topic']: c for c in json.loads(frame)['channels']})
        subscribe = {'op': 'subscribe', 'subscriptions': [{'id': 1, 'channelId': channels[topic]['id']}]}
        await ws.send(json.dumps(subscribe))
        while True:
            frame = await asyncio.wait_for(ws.recv(), timeout)
            if isinstance(frame, bytes) and frame[0] == 1:   # data: op, subscription, log time, payload
                assert int.from_bytes(frame[1:5], 'little') == 1
                return channels, int.from_bytes(frame[5:13], 'little'), frame[13:]


def test_blimp_demo_foxglove_serves_the_running_loop(tmp_path):
    pytest.importorskip('foxglove', reason='the optional extra foxglove (requirements-foxglove.txt)')
    pytest.importorskip('websockets')
    err = tmp_path / 'demo.err'
    with err.open('w') as stderr:   # a file, not a pipe: nobody reads the demo's progress lines here
        proc = subprocess.Popen([sys.executable, '-m', 'blimp_learning.apps.cli', 'demo', '--foxglove', '0',
                                 '--duration', '60', '--pace', '4', '--no-record'],
                                stderr=stderr, stdout=subprocess.DEVNULL)
    try:
        port = int(wait_for_line(err, r'foxglove: ws://127\.0\.0\.1:(\d+)', 120).group(1))
        channels, log_time, payload = asyncio.run(first_message(port, STATE))
        assert layout_topics() <= set(channels)            # the layout's panels have their topics live
        assert channels[STATE]['encoding'] == 'cdr' and channels[STATE]['schemaEncoding'] == 'ros2msg'
        assert channels[STATE]['schemaName'] == 'nav_msgs/msg/Odometry'
        msg = TYPESTORE.deserialize_cdr(payload, 'nav_msgs/msg/Odometry')
        h, hdot = msg.pose.pose.position.z, msg.twist.twist.linear.z
        assert np.isfinite([h, hdot]).all() and abs(h) < 2 and msg.header.frame_id == 'map'
        stamp = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
        assert abs(log_time - stamp) <= 250_000_000     # logged at sim time, within a state period
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
