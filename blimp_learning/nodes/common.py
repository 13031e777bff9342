"""What every node of the suite shares: parameters from a config dataclass, diagnostics, main().

Parameters are declared from a dataclass's defaults (one field, one parameter), read back
into the dataclass and validated by its ``validate()``; a run-time change is accepted only if
the whole new configuration validates, otherwise it is rejected with the reason and the old
value kept (STYLE.md, ros2/demos).
"""
import dataclasses
import time
from collections import Counter
from typing import Callable, Dict, Iterable, Type

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability

from blimp_learning.contract import CONTRACT, STATE, TARGET
from blimp_learning.node_main import run_node


def rclpy_qos(qos, depth_min: int = 1) -> QoSProfile:
    """The rclpy QoSProfile of a contract or recorded rosbags Qos (depth, reliability, durability)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=max(depth_min, int(qos.depth)),
        reliability=(ReliabilityPolicy.BEST_EFFORT if qos.reliability == QosReliability.BEST_EFFORT
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.durability == QosDurability.TRANSIENT_LOCAL
                    else DurabilityPolicy.VOLATILE))


# The topic contract's QoS, from ``contract``.
STATE_QOS = rclpy_qos(CONTRACT[STATE].qos)      # state and motor command
LATCHED_QOS = rclpy_qos(CONTRACT[TARGET].qos)   # target and Jacobians
LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
          'ERROR': DiagnosticStatus.ERROR, 'STALE': DiagnosticStatus.STALE}


class ConfigError(ValueError):
    """A parameter value the node cannot run with; the message names the parameter."""


def _coerce(name: str, value, default):
    """Value converted to the type of the field's default (YAML ints for floats are fine)."""
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(default, int):
            if isinstance(value, bool) or float(value) != int(value):
                raise TypeError
            return int(value)
        if isinstance(default, float):
            return float(value)
        if isinstance(default, str):
            return str(value)
        if isinstance(default, (list, tuple)):
            return [float(v) for v in value]
    except (TypeError, ValueError):
        pass
    raise ConfigError(f'parameter {name}: expected {type(default).__name__}, got {value!r}')


def _param_value(value):
    return list(value) if isinstance(value, tuple) else value


def declare_config(node: Node, config_cls: Type, on_change: Callable = None, fixed: Iterable[str] = ()):
    """Declare one parameter per field of ``config_cls``; return the validated config.

    Raises ConfigError naming the parameter when a start-up value is invalid. When
    ``on_change`` is given it is called with the new config after an accepted run-time change.
    A run-time change is rejected (reason given, old value kept) when the new configuration
    does not validate, or when it changes a parameter of ``fixed``: those are read once at
    start-up (timers, buffers), so accepting a new value would be a lie.
    """
    fixed = frozenset(fixed)
    defaults = config_cls()
    fields = [f.name for f in dataclasses.fields(config_cls)]
    for name in fields:
        node.declare_parameter(name, _param_value(getattr(defaults, name)),
                               ParameterDescriptor(dynamic_typing=True))
    values = {name: node.get_parameter(name).value for name in fields}
    config = build_config(config_cls, values)

    def on_set(params: Iterable) -> SetParametersResult:
        current = {name: node.get_parameter(name).value for name in fields}
        current.update({p.name: p.value for p in params if p.name in current})
        try:
            new = build_config(config_cls, current)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for p in params:
            if p.name in fixed and getattr(new, p.name) != getattr(config, p.name):
                return SetParametersResult(successful=False, reason=(
                    f'parameter {p.name}: fixed at start-up; restart the node to change it'))
        if on_change is not None:
            on_change(new)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return config


def build_config(config_cls: Type, values: Dict):
    """The dataclass built from parameter values, validated; ConfigError on a bad value."""
    defaults = config_cls()
    kwargs = {}
    for f in dataclasses.fields(config_cls):
        default = getattr(defaults, f.name)
        value = values.get(f.name, default)
        kwargs[f.name] = _coerce(f.name, value, default)
        if isinstance(default, tuple):
            kwargs[f.name] = tuple(kwargs[f.name])
    try:
        return config_cls(**kwargs).validate()
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc


def status(name: str, level: str, message: str, values: Dict) -> DiagnosticStatus:
    """One DiagnosticStatus with string key-values."""
    return DiagnosticStatus(level=LEVELS[level], name=name, message=message, hardware_id='blimp',
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def diagnostic_array(node: Node, *statuses: DiagnosticStatus) -> DiagnosticArray:
    """A DiagnosticArray stamped with the node's clock.

    /diagnostics is global: with two blimps the statuses tell them apart by ``hardware_id``, the
    node's namespace (``blimp2`` in /blimp2; ``blimp`` at the root).
    """
    for s in statuses:
        s.hardware_id = node.get_namespace().strip('/') or 'blimp'
    msg = DiagnosticArray(status=list(statuses))
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


class RateLimitedLog:
    """Logs each kind of problem at most once per ``period`` seconds (wall time).

    ``logged`` and ``suppressed`` count, per kind, the warnings written and those held back.
    """

    def __init__(self, logger, period: float = 5.0):
        self.logger, self.period = logger, period
        self._last: Dict[str, float] = {}
        self.logged: Counter = Counter()
        self.suppressed: Counter = Counter()

    def warn(self, kind: str, message: str) -> bool:
        """Warn about ``kind`` unless it was warned about recently; return whether it logged."""
        now = time.monotonic()
        last = self._last.get(kind)
        if last is not None and now - last < self.period:
            self.suppressed[kind] += 1
            return False
        self._last[kind] = now
        self.logged[kind] += 1
        self.logger.warning(f'{kind}: {message}')
        return True


def run(node_factory: Callable, args=None, prog: str = '') -> int:
    """Create the node and spin it; Ctrl-C and SIGTERM exit quietly, bad parameters exit 1."""
    return run_node(node_factory, args, prog, config_errors=(ConfigError,))
