"""The recorded topics of DESIGN.md section 3: name, type and offered QoS (no rclpy).

The QoS here is what the contract's publishers offer; the recorder writes it into the bag
(``offered_qos_profiles``) so a player re-latches the transient_local topics.
"""
from dataclasses import dataclass

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

# rmw's "infinite" duration, as rosbag2 writes it.
INFINITE = QosTime(9223372036, 854775807)

STATE = '/blimp/state'
COMMAND = '/blimp/motor_cmd'
TARGET = '/blimp/learner/target'
JACOBIANS = '/blimp/learner/jacobians'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'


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

    Other topics get the default QoS (reliable, volatile, depth 10). ValueError otherwise.
    """
    name, sep, msgtype = entry.partition(':')
    name = name.strip()
    if sep:
        msgtype = msgtype.strip()
        if msgtype.count('/') != 2:
            raise ValueError(f'topic {entry!r}: type must be pkg/msg/Type')
        return TopicSpec(name, msgtype, make_qos(10))
    if name not in CONTRACT:
        raise ValueError(f'topic {name!r} is not in the contract ({", ".join(CONTRACT)}); '
                         f'give other topics as name:pkg/msg/Type')
    return CONTRACT[name]
