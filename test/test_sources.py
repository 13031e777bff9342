"""The one-source decision (no ROS): who is extra, when a topic holds and resumes, the counts."""
import pytest

from blimp_learning.sources import Publisher, SourceGuard, SourceLog, node_name

CMD, STATE = '/blimp/motor_cmd', '/blimp/state'
CTRL, TELEOP, TELEOP2 = Publisher('/blimp_controller_node', 'aa'), Publisher('/teleop', 'bb'), \
    Publisher('/teleop', 'cc')


def test_node_names_are_fully_qualified():
    assert node_name('/', 'sim') == '/sim'
    assert node_name('/blimp2', 'sim') == '/blimp2/sim'


def test_one_publisher_or_none_is_not_an_intrusion():
    guard = SourceGuard([CMD, STATE])
    assert guard.check({CMD: [], STATE: []}) == []
    assert guard.check({CMD: [CTRL], STATE: []}) == []
    assert not guard.holding
    assert guard.report()[0] == 'OK'
    assert guard.counts['checks'] == 2 and guard.counts['intrusions'] == 0


def test_a_second_publisher_is_named_as_the_extra_one_and_the_topic_resumes_when_it_leaves():
    guard = SourceGuard([CMD, STATE])
    guard.check({CMD: [CTRL]})
    changes = guard.check({CMD: [TELEOP, CTRL]})
    assert [topic for topic, _ in changes] == [CMD]
    intrusion = changes[0][1]
    assert intrusion.first == CTRL and intrusion.extra == (TELEOP,)
    assert guard.holding and guard.intruded(CMD) and not guard.intruded(STATE)
    level, message, values = guard.report()
    assert level == 'ERROR'
    assert 'extra /teleop' in message and 'first /blimp_controller_node' in message
    assert values['publishers_/blimp/motor_cmd'] == '/blimp_controller_node, /teleop'
    # The same two at the next look: still held, no new change, the held look counted.
    assert guard.check({CMD: [CTRL, TELEOP]}) == []
    assert guard.counts['checks_held'] == 2 and guard.counts['intrusions'] == 1
    # A third arrives (same node name, another endpoint): a change, one more extra publisher.
    changes = guard.check({CMD: [CTRL, TELEOP, TELEOP2]})
    assert changes[0][1].extra == (TELEOP, TELEOP2)
    assert guard.counts['intrusions'] == 1 and guard.counts['extra_publishers'] == 2
    assert guard.check({CMD: [CTRL]}) == [(CMD, None)]
    assert not guard.holding and guard.counts['cleared'] == 1
    assert guard.report()[0] == 'OK'
    guard.check({CMD: [CTRL, TELEOP]})            # back again: a second intrusion
    assert guard.counts['intrusions'] == 2 and guard.counts['intrusions_/blimp/motor_cmd'] == 2


def test_two_publishers_at_the_first_look_are_both_named():
    guard = SourceGuard([STATE])
    (_, intrusion), = guard.check({STATE: [TELEOP, CTRL]})
    assert intrusion.first is None and set(intrusion.extra) == {CTRL, TELEOP}
    assert intrusion.describe() == ('2 publishers on /blimp/state (expected 1): '
                                    '/blimp_controller_node, /teleop')


def test_the_one_left_becomes_the_first_even_if_it_came_second():
    guard = SourceGuard([CMD])
    guard.check({CMD: [CTRL]})
    guard.check({CMD: [CTRL, TELEOP]})
    guard.check({CMD: [TELEOP]})                  # the controller left
    (_, intrusion), = guard.check({CMD: [TELEOP, CTRL]})
    assert intrusion.first == TELEOP and intrusion.extra == (CTRL,)


def test_bad_use_is_a_clear_error():
    with pytest.raises(ValueError, match='no topics'):
        SourceGuard([])
    with pytest.raises(ValueError, match='not guarding'):
        SourceGuard([CMD]).check({'/other': []})


def test_the_log_keeps_every_node_the_most_at_once_and_when_there_were_more():
    log = SourceLog()
    log.observe(1.0, {CMD: [CTRL], STATE: []})
    log.observe(2.0, {CMD: [CTRL, TELEOP]})
    log.observe(3.0, {CMD: [CTRL, TELEOP]})
    log.observe(4.0, {CMD: [CTRL]})
    log.observe(5.0, {CMD: [CTRL, TELEOP2]})
    back = SourceLog.from_json(log.to_json())
    assert back.nodes == {CMD: ['/blimp_controller_node', '/teleop'], STATE: []}
    assert back.most == {CMD: 2, STATE: 0}
    assert back.multiple[CMD] == [[2.0, 3.0], [5.0, 5.0]]
    assert back.crowded([CMD, STATE]) == [CMD]


def test_a_log_that_is_not_one_is_refused():
    for text in ('[1, 2]', '{"/a": {"nodes": []}}', 'not json'):
        with pytest.raises(ValueError, match='not a publisher log'):
            SourceLog.from_json(text)
