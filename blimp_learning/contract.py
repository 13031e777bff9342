"""The topic contract: names, types, QoS, layouts and validators, with no ROS message package.

The topics of the README's table as plain data. The nodes (through ``msgs``), the bag reader
and the offline analysis read and check messages with the same functions, which take the plain
fields of a message: a Float64MultiArray as ``(dims, offset, data)`` with ``dims`` a sequence of
``(label, size, stride)``, an Odometry as its stamp and the two values. Every ``*_values``
function raises ``ValueError`` with the reason when the fields break the contract.

The QoS is what the contract's publishers offer; the recorder writes it into the bag
(``offered_qos_profiles``) so a player re-latches the transient_local topics.
"""
import struct
from dataclasses import dataclass, replace
from typing import Sequence, Tuple

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

# rmw's "infinite" duration, as rosbag2 writes it.
INFINITE = QosTime(9223372036, 854775807)

# The names at the root namespace, as a bag recorded there holds them. Nodes use them relative
# (``relative(STATE)`` = 'blimp/state'), resolved in their own namespace; GLOBAL ones stay absolute.
STATE = '/blimp/state'
COMMAND = '/blimp/motor_cmd'
TARGET = '/blimp/learner/target'
JACOBIANS = '/blimp/learner/jacobians'
CONTACT = '/blimp/contact'   # a wall contact in the period ending at its stamp (docs/driver_contract.md §2a)
MODEL_MAP = '/blimp/learner/model_map'   # the model's uncertainty, an image (evaluation/model_map.py)
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
GLOBAL = (DIAGNOSTICS, CLOCK)
#: The operator's goal height (geometry_msgs/PointStamped, z in STATE_FRAME): not recorded, so not
#: in CONTRACT (docs/architecture.md §4).
GOAL = '/blimp/goal'


def hardware_id(namespace: str) -> str:
    """The hardware_id of the /diagnostics statuses of nodes in ``namespace``.

    The namespace without its slashes (``blimp2`` in /blimp2), ``blimp`` at the root.
    """
    return namespace.strip('/') or 'blimp'


def relative(name: str) -> str:
    """The name a node uses for contract topic ``name``: relative, except for the GLOBAL ones."""
    return name if name in GLOBAL else name.lstrip('/')


def relative_in_bag(name: str) -> str:
    """A recorded topic's name without the namespace it was recorded in, if it is a contract topic.

    ``/blimp2/blimp/state`` and ``/blimp/state`` give ``blimp/state``; GLOBAL and other topics
    are returned unchanged.
    """
    for root in CONTRACT:
        if root not in GLOBAL and (name == root or name.endswith(root)):
            return relative(root)
    return name


def make_qos(depth: int, reliable: bool = True, transient_local: bool = False) -> Qos:
    """A keep-last rosbags Qos with infinite deadline, lifespan and lease."""
    return Qos(QosHistory.KEEP_LAST, depth,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               INFINITE, INFINITE, QosLiveliness.AUTOMATIC, INFINITE, False)


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic: name, ``pkg/msg/Type`` and the QoS its publisher offers."""

    name: str
    msgtype: str
    qos: Qos

    @property
    def transient_local(self) -> bool:
        """True if the publisher latches (late joiners get the last message)."""
        return self.qos.durability == QosDurability.TRANSIENT_LOCAL

    @property
    def reliable(self) -> bool:
        """True for reliable delivery."""
        return self.qos.reliability != QosReliability.BEST_EFFORT


CONTRACT = {spec.name: spec for spec in [
    TopicSpec(STATE, 'nav_msgs/msg/Odometry', make_qos(10)),
    TopicSpec(COMMAND, 'std_msgs/msg/Float64MultiArray', make_qos(10)),
    TopicSpec(TARGET, 'std_msgs/msg/Float64MultiArray', make_qos(1, transient_local=True)),
    TopicSpec(JACOBIANS, 'std_msgs/msg/Float64MultiArray', make_qos(1, transient_local=True)),
    TopicSpec(CONTACT, 'std_msgs/msg/Header', make_qos(10)),
    TopicSpec(MODEL_MAP, 'sensor_msgs/msg/Image', make_qos(1)),
    TopicSpec(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', make_qos(10)),
    # rclcpp's ClockQoS: best effort, depth 1.
    TopicSpec(CLOCK, 'rosgraph_msgs/msg/Clock', make_qos(1, reliable=False)),
]}


def topic_spec(entry: str) -> TopicSpec:
    """Spec of a contract topic name, or of ``name:pkg/msg/Type`` for any other topic.

    A contract name may be relative (``blimp/state``) or absolute (``/blimp/state``); the spec
    keeps the name as given, for the node to resolve in its namespace. Other topics get the
    default QoS (reliable, volatile, depth 10). ValueError otherwise.
    """
    name, sep, msgtype = entry.partition(':')
    name = name.strip()
    if sep:
        msgtype = msgtype.strip()
        if msgtype.count('/') != 2:
            raise ValueError(f'topic {entry!r}: type must be pkg/msg/Type')
        return TopicSpec(name, msgtype, make_qos(10))
    spec = CONTRACT.get(name if name.startswith('/') else '/' + name)
    if spec is None or (not name.startswith('/') and spec.name in GLOBAL):
        raise ValueError(f'topic {name!r} is not in the contract '
                         f'({", ".join(relative(n) for n in CONTRACT)}); '
                         f'give other topics as name:pkg/msg/Type')
    return replace(spec, name=name)


# --- layouts ---------------------------------------------------------------------------------

STATE_FRAME = 'map'
STATE_CHILD_FRAME = 'base_link'
COMMAND_LABEL = 'motor'
TARGET_LABEL = 's*,a*'
TARGET_OFFSET = 3     # [stamp.sec, stamp.nanosec, model_seq]
JACOBIAN_OFFSET = 4   # [stamp.sec, stamp.nanosec, model_seq, dt]
#: With the action's ends (one action): [.., dt, braking toward the ceiling, toward the floor],
#: then [A | B | f* | s'(a_min) | s'(a_max)] (``jacobian_ends``).
JACOBIAN_ENDS_OFFSET = 6
JACOBIAN_BRAKING = slice(4, JACOBIAN_ENDS_OFFSET)   # where the wider form's header holds the braking


def jacobian_trailing_columns(offset: int) -> int:
    """The columns after [A | B]: f*, and in the wider form (data_offset 6) the action's two ends."""
    return 3 if offset == JACOBIAN_ENDS_OFFSET else 1


MODEL_MAP_ENCODING = 'rgb8'

Dims = Sequence[Tuple[str, int, int]]   # MultiArrayDimension (label, size, stride), outermost first


def dims_of(layout) -> Tuple[Tuple[str, int, int], ...]:
    """The ``dims`` of a MultiArrayLayout (an rclpy message or a rosbags dataclass)."""
    return tuple((d.label, int(d.size), int(d.stride)) for d in layout.dim)


def stamp_ns(t: float) -> Tuple[int, int]:
    """(sec, nanosec) of a non-negative time [s], rounded to the nanosecond."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def _finite(values, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{what}: non-finite value')
    return arr


def valid_stamp_and_seq(prefix: np.ndarray) -> np.ndarray:
    """Per row of ``[sec, nanosec, model_seq, ...]`` (..., >=3): True where all three are valid.

    sec a non-negative integer, nanosec an integer in [0, 1e9), model_seq a non-negative integer
    below 2**53 (exact in a double).
    """
    sec, nanosec, seq = prefix[..., 0], prefix[..., 1], prefix[..., 2]
    with np.errstate(invalid='ignore'):
        return ((sec >= 0) & (sec == np.floor(sec)) & (nanosec >= 0) & (nanosec < 1e9)
                & (nanosec == np.floor(nanosec)) & (seq >= 0) & (seq == np.floor(seq)) & (seq < 2.0 ** 53))


def _stamp_and_seq(data: np.ndarray, what: str) -> Tuple[float, int]:
    """(t, model_seq) of a ``[sec, nanosec, model_seq, ...]`` prefix; ValueError if not integers."""
    sec, nanosec, seq = data[:3]
    if not valid_stamp_and_seq(np.array([sec, nanosec, 0.0])):
        raise ValueError(f'{what}: stamp ({sec}, {nanosec}) is not a valid sec, nanosec pair')
    if not valid_stamp_and_seq(data[:3]):
        raise ValueError(f'{what}: model_seq {seq} is not a non-negative integer')
    return sec + nanosec * 1e-9, int(seq)


# --- /blimp/state: nav_msgs/Odometry -----------------------------------------------------------

def state_values(h: float, hdot: float) -> np.ndarray:
    """The state [h, ḣ] of an Odometry's ``pose.pose.position.z`` and ``twist.twist.linear.z``."""
    return _finite([h, hdot], 'state')


def state_of(msg) -> Tuple[float, np.ndarray]:
    """(t, s = [h, ḣ]) of an Odometry (an rclpy message or a rosbags dataclass); ValueError if non-finite."""
    s = state_values(msg.pose.pose.position.z, msg.twist.twist.linear.z)
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, s


def odometry_offsets(data: bytes) -> Tuple[int, int, int]:
    """(end of the strings, offset of position.z, offset of twist.linear.z) in a CDR Odometry."""
    # CDR aligns relative to the end of the 4-byte encapsulation header.
    p = 8                                            # header.stamp
    (n,) = struct.unpack_from('<I', data, 4 + p)     # header.frame_id
    p = cdr_align(p + 4 + n, 4)
    (n,) = struct.unpack_from('<I', data, 4 + p)     # child_frame_id
    p = cdr_align(p + 4 + n, 8)                      # pose.pose.position.x
    # position (3), orientation (4), pose covariance (36) doubles, then twist.linear.
    return 4 + p, 4 + p + 16, 4 + p + 8 * (3 + 4 + 36) + 16


def cdr_align(offset: int, n: int) -> int:
    """``offset`` rounded up to a multiple of ``n``: where CDR puts a field of n-byte alignment."""
    return (offset + n - 1) // n * n


def state_of_cdr(data: bytes) -> Tuple[float, np.ndarray]:
    """``state_of`` a little-endian CDR Odometry as DDS delivers it, without building the message.

    ValueError if the state is not finite; the caller decodes a big-endian one itself.
    """
    sec, nanosec = struct.unpack_from('<iI', data, 4)
    _, z, hdot = odometry_offsets(data)
    s = state_values(struct.unpack_from('<d', data, z)[0], struct.unpack_from('<d', data, hdot)[0])
    return sec + nanosec * 1e-9, s


def contact_of(msg) -> float:
    """The stamp [s] of a /blimp/contact Header: that of the state ending the period that touched."""
    return msg.stamp.sec + msg.stamp.nanosec * 1e-9


# --- /blimp/motor_cmd: std_msgs/Float64MultiArray ----------------------------------------------

def command_layout(n_actions: int) -> Tuple[Dims, int]:
    """(dims, offset) of a command of ``n_actions`` values: one dim labelled ``motor``, offset 0."""
    return ((COMMAND_LABEL, n_actions, n_actions),), 0


def check_command_layout(dims: Dims, offset: int, size: int, n_actions: int) -> None:
    """ValueError unless a command of ``size`` values with this layout carries ``n_actions``.

    The values are ``data[offset:]`` (what comes before is not the command). The layout may be
    empty (as ros2_control's forward command controller accepts); when it has dims they must
    describe the values: one dim whose size is their number.
    """
    n_values = max(size - offset, 0)
    if n_values != n_actions:
        raise ValueError(f'motor command: expected {n_actions} value(s), got {n_values}')
    if dims and (len(dims) != 1 or dims[0][1] != n_values):
        raise ValueError(f'motor command: layout {[(d[0], d[1]) for d in dims]} does not describe '
                         f'{n_values} value(s)')


def command_values(dims: Dims, offset: int, data, n_actions: int) -> np.ndarray:
    """Action vector ``data[offset:]`` of a motor command; ValueError on a wrong size or value."""
    data = np.asarray(data, dtype=float)
    check_command_layout(dims, offset, data.size, n_actions)
    return _finite(data[offset:], 'motor command')


# --- /blimp/learner/target ---------------------------------------------------------------------

def target_fields(t: float, model_seq: int, s_star, a_star) -> Tuple[Dims, int, list]:
    """(dims, offset, data) of a target: ``[sec, nanosec, model_seq, s*..., a*...]``."""
    x = np.concatenate([np.ravel(s_star), np.ravel(a_star)]).astype(float)
    sec, nanosec = stamp_ns(t)
    return (((TARGET_LABEL, x.size, x.size),), TARGET_OFFSET,
            [float(sec), float(nanosec), float(model_seq)] + x.tolist())


def check_target_layout(dims: Dims, offset: int, size: int, n_states: int, n_actions: int) -> None:
    """ValueError unless a target of ``size`` values with this layout fits the contract."""
    if offset != TARGET_OFFSET:
        raise ValueError(f'target: data_offset {offset}, expected {TARGET_OFFSET}')
    if size != TARGET_OFFSET + n_states + n_actions:
        raise ValueError(f'target: expected {TARGET_OFFSET + n_states + n_actions} values, got {size}')
    if dims and (len(dims) != 1 or dims[0][1] != n_states + n_actions):
        raise ValueError(f'target: layout {[(d[0], d[1]) for d in dims]} does not describe '
                         f'{n_states + n_actions} values')


def target_values(dims: Dims, offset: int, data, n_states: int = 2, n_actions: int = 1):
    """(t, model_seq, s*, a*) of a target; ValueError if it breaks the contract."""
    data = np.asarray(data, dtype=float)
    check_target_layout(dims, offset, data.size, n_states, n_actions)
    _finite(data, 'target')
    t, seq = _stamp_and_seq(data, 'target')
    x = data[TARGET_OFFSET:]
    return t, seq, x[:n_states], x[n_states:]


# --- /blimp/learner/jacobians ------------------------------------------------------------------

def jacobians_fields(t: float, model_seq: int, dt: float, A, B, f, f_ends=None,
                     braking=None) -> Tuple[Dims, int, list]:
    """(dims, offset, data): ``[sec, nanosec, model_seq, dt]``, then row-major ``[A | B | f*]``.

    With ``f_ends`` ((2, n): the model's s' at s* for a_min and a_max, one action) and
    ``braking`` ((2,): the deceleration [m/s²] from rest at the box's ceiling with a_min and at
    its floor with a_max), the header gains the two braking values (data_offset 6) and the
    matrix two columns, ``[A | B | f* | s'(a_min) | s'(a_max)]``.
    """
    A = np.atleast_2d(A)
    n = A.shape[0]
    M = np.hstack([A, np.reshape(B, (n, -1)), np.reshape(f, (n, 1))]).astype(float)
    header = [float(dt)]
    if f_ends is not None:
        M = np.hstack([M, np.reshape(f_ends, (2, n)).T.astype(float)])
        header += [float(v) for v in np.ravel(braking)]
    rows, cols = M.shape
    sec, nanosec = stamp_ns(t)
    return ((('rows', rows, rows * cols), ('cols', cols, cols)), 3 + len(header),
            [float(sec), float(nanosec), float(model_seq)] + header + M.ravel().tolist())


def check_jacobians_layout(dims: Dims, offset: int, size: int, n_states: int, n_actions: int) -> None:
    """ValueError unless Jacobians of ``size`` values with this layout fit the contract (either form)."""
    ends = offset == JACOBIAN_ENDS_OFFSET and n_actions == 1
    if offset != JACOBIAN_OFFSET and not ends:
        raise ValueError(f'jacobians: data_offset {offset}, expected {JACOBIAN_OFFSET} '
                         f'(or {JACOBIAN_ENDS_OFFSET} with the action\'s ends, one action)')
    rows, cols = n_states, n_states + n_actions + jacobian_trailing_columns(offset)
    if tuple(map(tuple, dims)) != (('rows', rows, rows * cols), ('cols', cols, cols)):
        raise ValueError(f'jacobians: layout must be rows={rows}, cols={cols} with strides')
    if size != offset + rows * cols:
        raise ValueError(f'jacobians: expected {offset + rows * cols} values, got {size}')


def jacobians_values(dims: Dims, offset: int, data, n_states: int = 2, n_actions: int = 1):
    """(t, model_seq, dt, A, B, f*) of Jacobians; ValueError if they break the contract."""
    data = np.asarray(data, dtype=float)
    check_jacobians_layout(dims, offset, data.size, n_states, n_actions)
    _finite(data, 'jacobians')
    t, seq = _stamp_and_seq(data, 'jacobians')
    dt = data[3]
    if dt <= 0:
        raise ValueError(f'jacobians: dt must be positive, got {dt}')
    M = data[offset:].reshape(n_states, -1)
    return t, seq, dt, M[:, :n_states], M[:, n_states:n_states + n_actions], M[:, n_states + n_actions]


def jacobian_ends(offset: int, data, n_states: int = 2):
    """(s'(a_min), s'(a_max)) (2, n) and braking (2,) of checked Jacobians; (None, None) without them."""
    if offset != JACOBIAN_ENDS_OFFSET:
        return None, None
    data = np.asarray(data, dtype=float)
    M = data[offset:].reshape(n_states, -1)
    return M[:, -2:].T.copy(), data[JACOBIAN_BRAKING].copy()
