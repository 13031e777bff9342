"""Round trips and rejections of the topic contract conversions (no ROS graph)."""
import numpy as np
import pytest

from blimp_learning.ros import msgs


def test_state_round_trip_and_frames():
    m = msgs.state_to_msg(12.75, [0.3, -0.2], h_var=1e-4)
    assert m.header.frame_id == 'map' and m.child_frame_id == 'base_link'
    assert m.pose.covariance[14] == 1e-4
    t, s = msgs.state_from_msg(m)
    assert t == pytest.approx(12.75)
    np.testing.assert_array_equal(s, [0.3, -0.2])


def test_state_rejects_nan():
    m = msgs.state_to_msg(1.0, [np.nan, 0.0])
    with pytest.raises(ValueError, match='non-finite'):
        msgs.state_from_msg(m)


@pytest.mark.parametrize('frame', ['map', '', 'a_frame_of_seven_plus'])
def test_a_serialized_state_reads_as_the_message_does(frame):
    from rclpy.serialization import serialize_message

    from blimp_learning.bag.writer import TYPESTORE
    m = msgs.state_to_msg(1234.56789, [0.3, -0.2], h_var=1e-4, hdot_var=2e-4)
    m.header.frame_id, m.child_frame_id = frame, frame * 2
    t, s = msgs.state_from_msg(m)
    odometry = 'nav_msgs/msg/Odometry'
    big = TYPESTORE.serialize_cdr(TYPESTORE.deserialize_cdr(serialize_message(m), odometry), odometry,
                                  little_endian=False)
    for raw in (serialize_message(m), big):   # little-endian, as DDS sends it here; big-endian
        t2, s2 = msgs.state_from_cdr(bytes(raw))
        assert t2 == t
        np.testing.assert_array_equal(s2, s)
    with pytest.raises(ValueError, match='non-finite'):
        msgs.state_from_cdr(serialize_message(msgs.state_to_msg(1.0, [0.0, np.inf])))


def test_command_round_trip_and_rejections():
    m = msgs.command_to_msg(0.5)
    assert m.layout.dim[0].label == 'motor'
    np.testing.assert_array_equal(msgs.command_from_msg(m), [0.5])
    with pytest.raises(ValueError, match='expected 1'):
        msgs.command_from_msg(msgs.command_to_msg([0.1, 0.2]))
    with pytest.raises(ValueError, match='non-finite'):
        msgs.command_from_msg(msgs.command_to_msg(np.inf))


def test_stamp_is_exact_past_float_ns_precision():
    t = 1_700_000_000.123456789
    stamp = msgs.sec_to_stamp(t)
    assert stamp.sec == 1_700_000_000
    assert abs(stamp.nanosec - 123456789) < 1000


def test_target_round_trip():
    m = msgs.target_to_msg(3.5, 7, [0.2, 0.1], [-0.4])
    assert m.layout.data_offset == 3
    t, seq, s, a = msgs.target_from_msg(m)
    assert (t, seq) == (pytest.approx(3.5), 7)
    np.testing.assert_array_equal(s, [0.2, 0.1])
    np.testing.assert_array_equal(a, [-0.4])
    m.data = list(m.data)[:-1]
    with pytest.raises(ValueError, match='expected 6'):
        msgs.target_from_msg(m)


def test_jacobians_layout_matches_contract():
    rng = np.random.default_rng(0)
    A, B, f = rng.normal(size=(2, 2)), rng.normal(size=(2, 1)), rng.normal(size=2)
    m = msgs.jacobians_to_msg(4.0, 9, 0.25, A, B, f)
    R, C = 2, 4
    assert [(d.label, d.size, d.stride) for d in m.layout.dim] == [('rows', R, R * C), ('cols', C, C)]
    full = np.hstack([A, B, f[:, None]])
    for i in range(R):
        for j in range(C):
            assert m.data[m.layout.data_offset + m.layout.dim[1].stride * i + j] == full[i, j]
    t, seq, dt, A2, B2, f2, f_ends, braking = msgs.jacobians_from_msg(m)
    assert (seq, dt, f_ends, braking) == (9, 0.25, None, None)
    np.testing.assert_array_equal(A2, A)
    np.testing.assert_array_equal(B2, B)
    np.testing.assert_array_equal(f2, f)


def test_jacobians_with_the_action_ends_carry_them_in_two_more_columns_and_the_header():
    rng = np.random.default_rng(1)
    A, B, f = rng.normal(size=(2, 2)), rng.normal(size=(2, 1)), rng.normal(size=2)
    ends = rng.normal(size=(2, 2))
    m = msgs.jacobians_to_msg(4.0, 9, 0.25, A, B, f, ends, [0.08, 0.15])
    assert [(d.label, d.size, d.stride) for d in m.layout.dim] == [('rows', 2, 12), ('cols', 6, 6)]
    assert m.layout.data_offset == 6 and list(m.data[3:6]) == [0.25, 0.08, 0.15]
    full = np.hstack([A, B, f[:, None], ends.T])   # column 4: s'(a_min), column 5: s'(a_max)
    np.testing.assert_array_equal(np.reshape(m.data[6:], (2, 6)), full)
    t, seq, dt, A2, B2, f2, ends2, braking = msgs.jacobians_from_msg(m)
    np.testing.assert_array_equal(np.hstack([A2, B2, f2[:, None]]), full[:, :4])
    np.testing.assert_array_equal(ends2, ends)
    assert braking.tolist() == [0.08, 0.15]
    m.layout.data_offset = 4   # the old header with the new matrix: refused
    with pytest.raises(ValueError, match='layout|values'):
        msgs.jacobians_from_msg(m)


def test_jacobians_rejects_wrong_layout():
    m = msgs.jacobians_to_msg(4.0, 9, 0.25, np.eye(2), np.ones((2, 1)), np.zeros(2))
    m.layout.dim[1].size = 3
    with pytest.raises(ValueError, match='layout'):
        msgs.jacobians_from_msg(m)
