"""Conversions between the topic contract's messages and numpy arrays (``contract`` checks them).

No rclpy here: only message classes, so the functions are tested without a ROS graph. Each
``*_from_msg`` hands the message's plain fields to the ``contract`` validator, which raises
``ValueError`` with the reason when the message breaks the contract; nodes catch it, count the
rejection and keep running.
"""
from typing import Tuple

import numpy as np
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from blimp_learning import contract
from blimp_learning.contract import STATE_CHILD_FRAME, STATE_FRAME


def sec_to_stamp(t: float) -> Time:
    """builtin_interfaces/Time of a non-negative number of seconds."""
    sec, nanosec = contract.stamp_ns(t)
    return Time(sec=sec, nanosec=nanosec)


def _multiarray(dims, offset: int, data) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in dims]
    msg.layout.data_offset = offset
    msg.data = list(data)
    return msg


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


class StateMessage:
    """One Odometry reused for every state a publisher sends: ``state_to_msg``'s fields set once.

    Per state only the stamp and s change (``__call__``); the frames, the orientation and the
    covariances (h and ḣ variances) are kept. rclpy serialises a message when it is published, so
    the next state may overwrite it. Per state, building the message anew (two 36-double
    covariances checked and converted) was most of the sim node's publishing.
    """

    def __init__(self, h_var: float = 0.0, hdot_var: float = 0.0):
        self.variances = (h_var, hdot_var)
        self.msg = state_to_msg(0.0, (0.0, 0.0), h_var, hdot_var)

    def __call__(self, stamp: Time, s) -> Odometry:
        """The message carrying s = [h, ḣ], stamped ``stamp``."""
        msg = self.msg
        msg.header.stamp = stamp
        msg.pose.pose.position.z = float(s[0])
        msg.twist.twist.linear.z = float(s[1])
        return msg


def state_from_msg(msg: Odometry) -> Tuple[float, np.ndarray]:
    """(t, s = [h, ḣ]) of an Odometry message; ValueError if non-finite."""
    return contract.state_of(msg)


def state_from_cdr(data: bytes) -> Tuple[float, np.ndarray]:
    """``state_from_msg`` of a serialized Odometry (a raw subscription's callback gets one).

    10x cheaper than rclpy's deserialisation, which builds every nested message; a node reads two
    values of it.
    """
    if data[1] == 1:   # CDR little-endian, what DDS sends on this machine
        return contract.state_of_cdr(data)
    from rclpy.serialization import deserialize_message
    return contract.state_of(deserialize_message(data, Odometry))


# --- /blimp/motor_cmd: std_msgs/Float64MultiArray -------------------------------------------

def command_to_msg(a) -> Float64MultiArray:
    """Forward-command message ``data=[a]`` with one dim labelled ``motor``."""
    a = np.atleast_1d(np.asarray(a, dtype=float))
    return _multiarray(*contract.command_layout(a.size), a.tolist())


class CommandMessage:
    """One motor command message reused for every command a publisher sends (``command_to_msg``'s).

    Only ``data`` changes per command; the layout is built once per number of actions. rclpy
    serialises a message when it is published, so the next command may overwrite it.
    """

    def __init__(self):
        self.msg = None

    def __call__(self, a) -> Float64MultiArray:
        """The command message ``data=[a]``."""
        a = np.atleast_1d(np.asarray(a, dtype=float))
        if self.msg is None or self.msg.layout.dim[0].size != a.size:
            self.msg = command_to_msg(a)
        else:
            self.msg.data = a.tolist()
        return self.msg


def command_from_msg(msg: Float64MultiArray, n_actions: int = 1) -> np.ndarray:
    """Action vector of a motor command (``contract.command_values``); ValueError if bad."""
    return contract.command_values(contract.dims_of(msg.layout), msg.layout.data_offset, msg.data, n_actions)


# --- /blimp/learner/target and /blimp/learner/jacobians -------------------------------------

def target_to_msg(t: float, model_seq: int, s_star, a_star) -> Float64MultiArray:
    """Target message: ``[sec, nanosec, model_seq, s*..., a*...]`` (data_offset 3)."""
    return _multiarray(*contract.target_fields(t, model_seq, s_star, a_star))


def target_from_msg(msg: Float64MultiArray, n_states: int = 2, n_actions: int = 1):
    """(t, model_seq, s*, a*) of a target message; ValueError if it breaks the contract."""
    return contract.target_values(contract.dims_of(msg.layout), msg.layout.data_offset, msg.data,
                                  n_states, n_actions)


def jacobians_to_msg(t: float, model_seq: int, dt: float, A, B, f, f_ends=None,
                     braking=None) -> Float64MultiArray:
    """Row-major ``[A | B | f*]`` after ``[sec, nanosec, model_seq, dt]``, and the action's ends.

    The layout is ``contract.jacobians_fields``'s.
    """
    return _multiarray(*contract.jacobians_fields(t, model_seq, dt, A, B, f, f_ends, braking))


def jacobians_from_msg(msg: Float64MultiArray, n_states: int = 2, n_actions: int = 1):
    """(t, model_seq, dt, A, B, f*, f_ends, braking) of Jacobians; ValueError if they break the contract.

    f_ends and braking are None in a message without the action's ends.
    """
    offset = msg.layout.data_offset
    values = contract.jacobians_values(contract.dims_of(msg.layout), offset, msg.data, n_states, n_actions)
    return (*values, *contract.jacobian_ends(offset, msg.data, n_states))


# --- blimp/learner/model_map: sensor_msgs/Image ----------------------------------------------

def image_to_msg(t: float, rgb: np.ndarray) -> Image:
    """An rgb8 Image of an (rows, cols, 3) uint8 array (row 0 at the top), stamped t."""
    msg = Image()
    msg.header.stamp = sec_to_stamp(t)
    msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
    msg.encoding = contract.MODEL_MAP_ENCODING
    msg.step = 3 * msg.width
    msg.data = np.ascontiguousarray(rgb, dtype=np.uint8).tobytes()
    return msg
