"""Parameters from a config dataclass, without rclpy: defaults, conversion and validation.

One field is one parameter (a field holding a dataclass gives ``field.sub`` ones). The nodes
declare them from here (``nodes.common.declare_config``) and the numpy core reads a params file
with the same conversion and validation (``bag.settings.controller_settings``), so a value means
the same, and is refused with the same message, in both.
"""
import dataclasses
from collections.abc import Sequence
from typing import Dict, Type


class ConfigError(ValueError):
    """A parameter value the node cannot run with; the message names the parameter."""


def _coerce(name: str, value, default):
    """Value converted to the type of the field's default; ConfigError naming ``name`` if it cannot be.

    An int is fine for a float and a list mixing ints and floats for a float list (what YAML
    gives for ``1`` and ``[-1, -0.6, -1]``); a float with an integral value is fine for an int.
    Text, booleans and lists never stand for numbers.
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
        if isinstance(default, int):
            v = number(value)
            if v != int(v):
                raise TypeError
            return int(v)
        if isinstance(default, float):
            return number(value)
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError
            return value
        if isinstance(default, (list, tuple)):
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
                raise TypeError
            if default and isinstance(default[0], str):
                if not all(isinstance(v, str) for v in value):
                    raise TypeError
                return list(value)
            return [number(v) for v in value]
    except (TypeError, ValueError, OverflowError):
        pass
    is_list = isinstance(default, (list, tuple))
    expected = ('list of text' if is_list and default and isinstance(default[0], str)
                else 'list of numbers' if is_list else type(default).__name__)
    raise ConfigError(f'parameter {name}: expected {expected}, got {value!r}')


def parameter_defaults(config_cls: Type) -> Dict:
    """Parameter name -> default, one per field; a field holding a dataclass gives ``field.sub`` ones."""
    out = {}
    defaults = config_cls()
    for f in dataclasses.fields(config_cls):
        value = getattr(defaults, f.name)
        if dataclasses.is_dataclass(value):
            out.update({f'{f.name}.{sub.name}': getattr(value, sub.name)
                        for sub in dataclasses.fields(value)})
        else:
            out[f.name] = value
    return out


def build_config(config_cls: Type, values: Dict):
    """The dataclass built from parameter values, validated; ConfigError on a bad value.

    A field holding a dataclass is built from the ``field.sub`` values.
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
            kwargs[f.name] = _coerce(name, values.get(name, default), default)
            if isinstance(default, tuple):
                kwargs[f.name] = tuple(kwargs[f.name])
        return cls(**kwargs)

    try:
        return build(config_cls, '').validate()
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc


def refuse_renamed(values: Dict, renamed: Dict[str, str]) -> None:
    """ConfigError naming the new name if ``values`` sets a parameter under an old one.

    rclpy ignores an undeclared parameter (and a reader of the file would too): the run would
    silently use the default.
    """
    for old, new in renamed.items():
        if old in values:
            raise ConfigError(f'parameter {old}: renamed {new}')
