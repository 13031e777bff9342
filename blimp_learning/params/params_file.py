"""Reading a ROS 2 params file (``--ros-args --params-file``) the way users write it, without ROS.

Two things a user writes every day break rclpy and rcl: a list mixing ints and floats
(``[-1, -0.6, -1]``: rclpy's ``Parameter`` raises TypeError, rcl's parser refuses the file)
and ``5e-3`` (YAML 1.1 reads a float without a dot as a string; rcl reads it as a double).
Here a number list with any float becomes a list of floats, and ``5e-3`` is a float; a list
mixing numbers with text or booleans is a ParamsFileError naming the parameter.
"""
import atexit
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

import yaml


class ParamsFileError(ValueError):
    """A params file that cannot be read; the message names the file and the parameter."""


class _Loader(getattr(yaml, 'CSafeLoader', yaml.SafeLoader)):
    """SafeLoader whose floats follow YAML 1.2 (``5e-3``, ``1e6`` are floats, as in rcl).

    libyaml's parser where PyYAML has it: the pure-Python one took 27 ms per node's file (read
    four times: checked, then loaded), as long as creating the node.
    """


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                 |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                 |\.[0-9_]+(?:[eE][-+][0-9]+)?
                 |[-+]?\.(?:inf|Inf|INF)
                 |\.(?:nan|NaN|NAN))$''', re.X),
    list('-+0123456789.'))


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def normalise(name: str, value):
    """``value`` as one ROS parameter type: a number list with a float in it becomes all floats."""
    if not isinstance(value, list) or not value:
        return value
    if all(_is_number(v) for v in value):
        return [float(v) for v in value] if any(isinstance(v, float) for v in value) else value
    kinds = {type(v) for v in value}
    if len(kinds) > 1:
        raise ParamsFileError(f'parameter {name}: a list must hold one kind of value (numbers, text or '
                              f'true/false), got {value!r}')
    return value


def load(path: Union[str, Path]) -> dict:
    """The whole params file as a dict; ParamsFileError if it cannot be read or is not a mapping.

    A YAML error names the file, line and column (``learner.yaml:12:5: not YAML: ...``).
    """
    return load_with_lines(path)[0]


def load_with_lines(path: Union[str, Path]) -> Tuple[dict, Dict[tuple, int]]:
    """(the params file as a dict, the line of each mapping key by its path of keys); see ``load``."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
        node = yaml.compose(text, Loader=_Loader)
        doc = (yaml.load(text, Loader=_Loader) if node is not None else None) or {}
    except OSError as exc:
        raise ParamsFileError(f'{path}: cannot read ({exc.strerror})') from None
    except UnicodeDecodeError as exc:
        raise ParamsFileError(f'{path}: not text ({exc.reason} at byte {exc.start})') from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f'{path}:{mark.line + 1}:{mark.column + 1}' if mark is not None else str(path)
        problem = ', '.join(p for p in (exc.context, exc.problem) if p)
        raise ParamsFileError(f'{where}: not YAML: {problem}') from None
    except yaml.YAMLError as exc:
        raise ParamsFileError(f'{path}: not YAML ({str(exc).splitlines()[0]})') from None
    if not isinstance(doc, dict):
        raise ParamsFileError(f'{path}: not a ROS params file (no node sections)')
    lines: Dict[tuple, int] = {}
    _key_lines(node, (), lines)
    return doc, lines


def _key_lines(node, keys: tuple, out: Dict[tuple, int]) -> None:
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            here = keys + (str(key.value),)
            out[here] = key.start_mark.line + 1
            _key_lines(value, here, out)


def node_parameters(path: Union[str, Path], node_name: str) -> Dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` (after the ``/**`` ones), flat and normalised."""
    doc = load(path)
    values: Dict[str, Any] = {}
    for key in ('/**', '/**/' + node_name, node_name, '/' + node_name):   # check.read_keys
        section = doc.get(key) or {}
        params = (section.get('ros__parameters') or {}) if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise ParamsFileError(f'{path}: section {key} has no ros__parameters mapping')
        for name, value in flat(params).items():
            try:
                values[name] = normalise(name, value)
            except ParamsFileError as exc:
                raise ParamsFileError(f'{path}: {exc}') from None
    return values


def flat(params: dict, prefix: str = '') -> Dict[str, Any]:
    """Nested mappings as dotted names (``runup: {scale: 1}`` → ``{'runup.scale': 1}``)."""
    out: Dict[str, Any] = {}
    for key, value in params.items():
        if isinstance(value, dict):
            out.update(flat(value, f'{prefix}{key}.'))
        else:
            out[prefix + str(key)] = value
    return out


def _normalised_tree(node, name: str = ''):
    if isinstance(node, dict):
        return {k: _normalised_tree(v, k) for k, v in node.items()}
    return normalise(name, node)


def _has_mixed(node) -> bool:
    if isinstance(node, dict):
        return any(_has_mixed(v) for v in node.values())
    return isinstance(node, list) and len({type(v) for v in node}) > 1


def rcl_readable(path: Union[str, Path]) -> Optional[str]:
    """A copy of the params file rcl can parse (number lists made floats), or None if it already can.

    The copy is a temporary file, removed when the interpreter exits.
    """
    doc = load(path)
    try:
        fixed = _normalised_tree(doc)
    except ParamsFileError as exc:
        raise ParamsFileError(f'{path}: {exc}') from None
    if not _has_mixed(doc):
        return None
    out = tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='params_', delete=False, encoding='utf-8')
    with out:
        yaml.safe_dump(fixed, out)
    atexit.register(os.unlink, out.name)
    return out.name


def ros_args_readable(argv: List[str]) -> List[str]:
    """``argv`` with every ``--params-file F`` rcl would refuse replaced by a readable copy.

    ParamsFileError names the file and parameter when no copy can fix it.
    """
    out = list(argv)
    for i, arg in enumerate(out[:-1]):
        if arg == '--params-file' and Path(out[i + 1]).is_file():
            fixed = rcl_readable(out[i + 1])
            if fixed is not None:
                out[i + 1] = fixed
    return out
