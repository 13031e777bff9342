"""Parameters from a config dataclass, without rclpy: defaults, conversion and validation.

One field is one parameter (a field holding a dataclass gives ``field.sub`` ones). The nodes
declare them from here (``ros.parameters.declare_config``) and every offline reader builds the
same dataclass with the same conversion and validation (``params.nodes.node_config``), so a value
means the same, and is refused with the same message, in both.

A field whose default is None takes its value from the others when the config is validated
(the sim's physics: the ``preset``'s); its type is the field's annotation (``Optional[float]``).
A config's ``warnings()``, when it has one, lists settings that run but are likely not meant.
"""
import dataclasses
import typing
from collections.abc import Sequence
from typing import Dict, List, Type


class ConfigError(ValueError):
    """A parameter value the node cannot run with; the message names the parameter."""


#: What each kind of value is called in a message.
_EXPECTED = {bool: 'true or false', int: 'an integer', float: 'a number', str: 'text'}
#: A stand-in default per annotated type, for fields whose default is None.
_PROTOTYPE = {bool: False, int: 0, float: 0.0, str: '', tuple: (0.0,), list: [0.0]}


def _expected(default) -> str:
    if isinstance(default, (list, tuple)):
        return 'a list of text' if default and isinstance(default[0], str) else 'a list of numbers'
    return _EXPECTED[type(default)]


def _coerce(name: str, value, default):
    """Value converted to the type of the field's default; ConfigError naming ``name`` if it cannot be.

    An int is fine for a float and a list mixing ints and floats for a float list (what YAML
    gives for ``1`` and ``[-1, -0.6, -1]``); a float with an integral value is fine for an int.
    Text, booleans and lists never stand for numbers. None for a list is the empty list (rcl
    reads ``[]`` as a parameter without a value).
    """
    def number(v):
        if isinstance(v, (bool, str)) or not isinstance(v, (int, float)):
            raise TypeError
        return float(v)

    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(default, int):   # a ROS integer parameter: 64 bits
            v = number(value)
            if v != int(v) or not -2.0 ** 63 <= v < 2.0 ** 63:
                raise TypeError
            return int(v)
        if isinstance(default, float):
            return number(value)
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError
            return value
        if isinstance(default, (list, tuple)):
            if value is None:
                return []
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
                raise TypeError
            if default and isinstance(default[0], str):
                if not all(isinstance(v, str) for v in value):
                    raise TypeError
                return list(value)
            return [number(v) for v in value]
    except (TypeError, ValueError, OverflowError):
        pass
    got = 'no value (an empty list, or nothing after the colon)' if value is None else repr(value)
    raise ConfigError(f'parameter {name}: expected {_expected(default)}, got {got}')


def _prototype(cls: Type, f: dataclasses.Field):
    """The default of field ``f`` of ``cls``, or for a None default a value of its annotated type."""
    default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
    if default is not None:
        return default
    kind = typing.get_type_hints(cls)[f.name]
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    if args:
        kind = typing.get_origin(args[0]) or args[0]
    return _PROTOTYPE[kind]


def parameter_defaults(config_cls: Type) -> Dict:
    """Parameter name -> default, one per field; a field holding a dataclass gives ``field.sub`` ones."""
    out = {}
    defaults = config_cls()
    for f in dataclasses.fields(config_cls):
        value = getattr(defaults, f.name)
        if dataclasses.is_dataclass(value):
            out.update({f'{f.name}.{name}': v for name, v in parameter_defaults(type(value)).items()})
        else:
            out[f.name] = value
    return out


def build_config(config_cls: Type, values: Dict):
    """The dataclass built from parameter values, validated; ConfigError on a bad value.

    A field holding a dataclass is built from the ``field.sub`` values; a value of None for a
    field whose default is None leaves it to ``validate`` (which fills it in).
    """
    def build(cls, prefix: str):
        defaults = cls()
        kwargs = {}
        for f in dataclasses.fields(cls):
            default = getattr(defaults, f.name)
            if dataclasses.is_dataclass(default):
                kwargs[f.name] = build(type(default), f'{prefix}{f.name}.')
                continue
            name = prefix + f.name
            value = values.get(name, default)
            if default is None and value is None:
                kwargs[f.name] = None
                continue
            prototype = _prototype(cls, f)
            kwargs[f.name] = _coerce(name, value, prototype)
            if isinstance(prototype, tuple):
                kwargs[f.name] = tuple(kwargs[f.name])
        return cls(**kwargs)

    try:
        return build(config_cls, '').validate()
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc


def config_warnings(config) -> List[str]:
    """The config's ``warnings()`` (settings that run but are likely not meant), [] if it has none."""
    warn = getattr(config, 'warnings', None)
    return list(warn()) if callable(warn) else []


def config_values(config) -> Dict:
    """Parameter name -> value of a built config (the inverse of ``build_config``; tuples as lists)."""
    out = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out.update({f'{f.name}.{k}': v for k, v in config_values(value).items()})
        else:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def refuse_renamed(values: Dict, renamed: Dict[str, str]) -> None:
    """ConfigError naming the new name if ``values`` sets a parameter under an old one.

    rclpy ignores an undeclared parameter (and a reader of the file would too): the run would
    silently use the default.
    """
    for old, new in renamed.items():
        if old in values:
            raise ConfigError(f'parameter {old}: renamed {new}')
