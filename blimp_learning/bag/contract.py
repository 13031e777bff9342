"""The recorded topics of DESIGN.md section 3: name, type and offered QoS (no rclpy).

The QoS here is what the contract's publishers offer; the recorder writes it into the bag
(``offered_qos_profiles``) so a player re-latches the transient_local topics.
"""
from dataclasses import dataclass, replace

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

# rmw's "infinite" duration, as rosbag2 writes it.
INFINITE = QosTime(9223372036, 854775807)

# The names at the root namespace, as a bag recorded there holds them. Nodes use them relative
# (``relative(STATE)`` = 'blimp/state'), resolved in their own namespace; GLOBAL ones stay absolute.
STATE = '/blimp/state'
COMMAND = '/blimp/motor_cmd'
TARGET = '/blimp/learner/target'
JACOBIANS = '/blimp/learner/jacobians'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
GLOBAL = (DIAGNOSTICS, CLOCK)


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
