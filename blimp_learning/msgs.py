"""Conversions between the topic contract (DESIGN.md section 3) and numpy arrays.

No rclpy here: only message classes, so the functions are tested without a ROS graph.
Every ``*_from_msg`` function raises ``ValueError`` with the reason when a message breaks
the contract; nodes catch it, count the rejection and keep running.
"""
from typing import Tuple

import numpy as np
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

STATE_FRAME = 'map'
STATE_CHILD_FRAME = 'base_link'
TARGET_OFFSET = 3     # [stamp.sec, stamp.nanosec, model_seq]
JACOBIAN_OFFSET = 4   # [stamp.sec, stamp.nanosec, model_seq, dt]


def stamp_to_sec(stamp: Time) -> float:
    """Seconds of a builtin_interfaces/Time."""
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(t: float) -> Time:
    """builtin_interfaces/Time of a non-negative number of seconds."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _finite(values, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{what}: non-finite value')
    return arr


def _stamp_and_seq(data: np.ndarray, what: str) -> Tuple[float, int]:
    """(t, model_seq) of a ``[sec, nanosec, model_seq, ...]`` prefix; ValueError if not integers."""
    sec, nanosec, seq = data[:3]
    if sec < 0 or sec != int(sec) or not 0 <= nanosec < 1e9 or nanosec != int(nanosec):
        raise ValueError(f'{what}: stamp ({sec}, {nanosec}) is not a valid sec, nanosec pair')
    if seq < 0 or seq != int(seq) or seq >= 2.0 ** 53:
        raise ValueError(f'{what}: model_seq {seq} is not a non-negative integer')
    return sec + nanosec * 1e-9, int(seq)


# --- /blimp/state: nav_msgs/Odometry ------------------------------------------------------

def state_to_msg(t: float, s, h_var: float = 0.0, hdot_var: float = 0.0) -> Odometry:
    """Odometry carrying s = [h, ḣ] at time t (z variance at index 14 of the covariances)."""
    msg = Odometry()
    msg.header.stamp = sec_to_stamp(t)
    msg.header.frame_id = STATE_FRAME
    msg.child_frame_id = STATE_CHILD_FRAME
    msg.pose.pose.position.z = float(s[0])
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.z = float(s[1])
    pose_cov = np.zeros(36)
    pose_cov[14] = h_var
    twist_cov = np.zeros(36)
    twist_cov[14] = hdot_var
    msg.pose.covariance = pose_cov
    msg.twist.covariance = twist_cov
    return msg


def state_from_msg(msg: Odometry) -> Tuple[float, np.ndarray]:
    """(t, s = [h, ḣ]) of an Odometry message; ValueError if non-finite."""
    s = _finite([msg.pose.pose.position.z, msg.twist.twist.linear.z], 'state')
    return stamp_to_sec(msg.header.stamp), s


# --- /blimp/motor_cmd: std_msgs/Float64MultiArray -------------------------------------------

def command_to_msg(a) -> Float64MultiArray:
    """Forward-command message ``data=[a]`` with one dim labelled ``motor``."""
    a = np.atleast_1d(np.asarray(a, dtype=float))
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='motor', size=a.size, stride=a.size)]
    msg.layout.data_offset = 0
    msg.data = a.tolist()
    return msg


def command_from_msg(msg: Float64MultiArray, n_actions: int = 1) -> np.ndarray:
    """Action vector of a motor command; ValueError on a wrong size or a non-finite value.

    The layout may be empty (as ros2_control's forward command controller accepts); when it has
    dims they must describe the data: one dim whose size is the number of values.
    """
    data = np.asarray(msg.data, dtype=float)[msg.layout.data_offset:]
    if data.size != n_actions:
        raise ValueError(f'motor command: expected {n_actions} value(s), got {data.size}')
    dims = msg.layout.dim
    if dims and (len(dims) != 1 or dims[0].size != data.size):
        raise ValueError(f'motor command: layout {[(d.label, d.size) for d in dims]} does not describe '
                         f'{data.size} value(s)')
    return _finite(data, 'motor command')


# --- /blimp/learner/target -------------------------------------------------------------------

def target_to_msg(t: float, model_seq: int, s_star, a_star) -> Float64MultiArray:
    """Target message: ``[sec, nanosec, model_seq, s*..., a*...]`` (data_offset 3)."""
    stamp = sec_to_stamp(t)
    x = np.concatenate([np.ravel(s_star), np.ravel(a_star)]).astype(float)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='s*,a*', size=x.size, stride=x.size)]
    msg.layout.data_offset = TARGET_OFFSET
    msg.data = [float(stamp.sec), float(stamp.nanosec), float(model_seq)] + x.tolist()
    return msg


def target_from_msg(msg: Float64MultiArray, n_states: int = 2, n_actions: int = 1):
    """(t, model_seq, s*, a*) of a target message; ValueError if it breaks the contract."""
    data = np.asarray(msg.data, dtype=float)
    if msg.layout.data_offset != TARGET_OFFSET:
        raise ValueError(f'target: data_offset {msg.layout.data_offset}, expected {TARGET_OFFSET}')
    if data.size != TARGET_OFFSET + n_states + n_actions:
        raise ValueError(f'target: expected {TARGET_OFFSET + n_states + n_actions} values, '
                         f'got {data.size}')
    dims = msg.layout.dim
    if dims and (len(dims) != 1 or dims[0].size != n_states + n_actions):
        raise ValueError(f'target: layout {[(d.label, d.size) for d in dims]} does not describe '
                         f'{n_states + n_actions} values')
    _finite(data, 'target')
    t, seq = _stamp_and_seq(data, 'target')
    x = data[TARGET_OFFSET:]
    return t, seq, x[:n_states], x[n_states:]


# --- /blimp/learner/jacobians ---------------------------------------------------------------

def jacobians_to_msg(t: float, model_seq: int, dt: float, A, B, f) -> Float64MultiArray:
    """Row-major ``[A | B | f*]`` (n × (n+m+1)) after ``[sec, nanosec, model_seq, dt]``."""
    A = np.atleast_2d(A)
    n = A.shape[0]
    M = np.hstack([A, np.reshape(B, (n, -1)), np.reshape(f, (n, 1))]).astype(float)
    rows, cols = M.shape
    stamp = sec_to_stamp(t)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='rows', size=rows, stride=rows * cols),
                      MultiArrayDimension(label='cols', size=cols, stride=cols)]
    msg.layout.data_offset = JACOBIAN_OFFSET
    msg.data = [float(stamp.sec), float(stamp.nanosec), float(model_seq), float(dt)] + M.ravel().tolist()
    return msg


def jacobians_from_msg(msg: Float64MultiArray, n_states: int = 2, n_actions: int = 1):
    """(t, model_seq, dt, A, B, f*) of a Jacobians message; ValueError if it breaks the contract."""
    dims = msg.layout.dim
    rows, cols = n_states, n_states + n_actions + 1
    if (len(dims) != 2 or dims[0].label != 'rows' or dims[1].label != 'cols'
            or dims[0].size != rows or dims[1].size != cols
            or dims[0].stride != rows * cols or dims[1].stride != cols):
        raise ValueError(f'jacobians: layout must be rows={rows}, cols={cols} with strides')
    if msg.layout.data_offset != JACOBIAN_OFFSET:
        raise ValueError(f'jacobians: data_offset {msg.layout.data_offset}, expected {JACOBIAN_OFFSET}')
    data = np.asarray(msg.data, dtype=float)
    if data.size != JACOBIAN_OFFSET + rows * cols:
        raise ValueError(f'jacobians: expected {JACOBIAN_OFFSET + rows * cols} values, got {data.size}')
    _finite(data, 'jacobians')
    t, seq = _stamp_and_seq(data, 'jacobians')
    dt = data[3]
    if dt <= 0:
        raise ValueError(f'jacobians: dt must be positive, got {dt}')
    M = data[JACOBIAN_OFFSET:].reshape(rows, cols)
    return (t, seq, dt,
            M[:, :n_states], M[:, n_states:n_states + n_actions], M[:, -1])
