"""What every node of the suite shares: parameters from a config dataclass, diagnostics, main().

Parameters are declared from a dataclass's defaults (one field, one parameter), read back
into the dataclass and validated by its ``validate()``; a run-time change is accepted only if
the whole new configuration validates, otherwise it is rejected with the reason and the old
value kept (as ros2/demos' nodes do).
"""
import dataclasses
import time
from collections import Counter
from typing import Callable, Dict, Iterable, List, Type

import rclpy.logging
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability

from blimp_learning.contract import CONTRACT, STATE, TARGET, hardware_id
from blimp_learning.params import nodes
from blimp_learning.params.build import (
    ConfigError,
    build_config,
    config_values,
    config_warnings,
    parameter_defaults,
    refuse_renamed,
)
from blimp_learning.params.params_file import ParamsFileError
from blimp_learning.ros.node_main import run_node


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


def _param_value(value):
    return list(value) if isinstance(value, tuple) else value


def declare_config(node: Node, config_cls: Type, on_change: Callable = None, read_only=(), renamed=None):
    """Declare one parameter per field of ``config_cls``; return the validated config.

    Every parameter has dynamic typing, so that whatever the params file holds reaches the
    conversion and validation here (rclpy's own check raises InvalidParameterTypeException
    for a ``1`` where ``1.0`` was declared). Raises ConfigError naming the parameter when a
    start-up value is invalid.

    A field is read-only (read once at start-up: timers, buffers, the model; ROS refuses a
    change to it) when it is in ``read_only``, when ``read_only`` is True, or when its field
    metadata says ``read_only``. A run-time change to the others is validated as a whole new
    configuration in the on-set callback (refused with the reason, old value kept) and, once
    ROS has set it, handed to ``on_change(config, changed names)`` (the post-set callback), so
    nothing applies a change that is then refused. The config's ``warnings()`` are logged at WARN.

    ``renamed`` (old name -> new name): a value under an old name is refused at start-up naming
    the new one (rclpy would ignore it silently); the old names are read-only placeholders.
    """
    renamed = renamed or {}
    for old, new in renamed.items():
        node.declare_parameter(old, '', ParameterDescriptor(
            dynamic_typing=True, read_only=True, description=f'renamed {new}'))
    refuse_renamed({old: node.get_parameter(old).value for old in renamed
                    if node.get_parameter(old).value != ''}, renamed)
    defaults = parameter_defaults(config_cls)
    names = list(defaults)
    fixed = set(names) if read_only is True else set(read_only or ())
    fixed |= {f.name for f in dataclasses.fields(config_cls) if f.metadata.get('read_only')}
    for name, default in defaults.items():
        node.declare_parameter(name, _param_value(default), ParameterDescriptor(
            dynamic_typing=True, read_only=name in fixed or name.split('.')[0] in fixed))
    config = build_config(config_cls, {name: node.get_parameter(name).value for name in names})
    # A parameter declared without a default (None: filled in by validate, the sim's physics from
    # its preset) shows the value in effect, so ``ros2 param get`` and the on-set check see it.
    resolved = config_values(config)
    unset = [Parameter(name, value=_param_value(resolved[name])) for name in names
             if node.get_parameter(name).value is None and resolved.get(name) is not None]
    if unset:
        node.set_parameters(unset)
    for message in config_warnings(config):
        node.get_logger().warning(message)

    def on_set(params: Iterable) -> SetParametersResult:
        current = {name: node.get_parameter(name).value for name in names}
        current.update({p.name: p.value for p in params if p.name in current})
        try:
            build_config(config_cls, current)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def after_set(params: Iterable) -> None:
        changed = frozenset(p.name for p in params if p.name in names)
        if changed:
            new = build_config(config_cls, {name: node.get_parameter(name).value for name in names})
            for message in config_warnings(new):
                node.get_logger().warning(message)
            on_change(new, changed)

    node.add_on_set_parameters_callback(on_set)
    if on_change is not None:
        node.add_post_set_parameters_callback(after_set)
    return config


def parameter_overrides_from_yaml(path, node_name: str = 'blimp_sim_node') -> List[Parameter]:
    """Parameters for ``node_name`` from a ROS params file (``/**``, then the node's own keys).

    For in-process use, where ``--params-file`` would apply to every node of the context. The
    file is checked against the nodes' declarations first (``params.nodes.check``: unknown keys,
    sections, another node's file are a ParamsFileError naming them; an empty file a WARN on
    the node's log); ints and floats may mix in a list.
    """
    values, warnings = nodes.checked_parameters(path, node_name)
    for message in warnings:
        rclpy.logging.get_logger(node_name).warning(message)
    out = []
    for name, value in values.items():
        try:
            out.append(Parameter(name, value=value))
        except TypeError:   # a type no ROS parameter holds (a mapping, a list of lists)
            raise ParamsFileError(f'{path}: parameter {name}: not a ROS parameter value: {value!r}') from None
    return out


def read_only_fields(config_cls: Type, read_only=()) -> tuple:
    """The names ``declare_config`` makes read-only for these arguments."""
    return tuple(f.name for f in dataclasses.fields(config_cls)
                 if f.name in set(read_only) or f.metadata.get('read_only'))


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
        s.hardware_id = hardware_id(node.get_namespace())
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
        due = self._due(kind)
        if due:
            self.logger.warning(f'{kind}: {message}')
        return due

    def error(self, kind: str, message: str) -> bool:
        """``warn`` at ERROR (a call site of rclpy's logger keeps one severity: its own line)."""
        due = self._due(kind)
        if due:
            self.logger.error(f'{kind}: {message}')
        return due

    def _due(self, kind: str) -> bool:
        now = time.monotonic()
        last = self._last.get(kind)
        if last is not None and now - last < self.period:
            self.suppressed[kind] += 1
            return False
        self._last[kind] = now
        self.logged[kind] += 1
        return True


def run(node_factory: Callable, args=None, prog: str = '') -> int:
    """Create the node and spin it; Ctrl-C and SIGTERM exit quietly, bad parameters exit 1."""
    return run_node(node_factory, args, prog, config_errors=(ConfigError,))
