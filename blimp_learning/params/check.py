"""A params file checked against what the nodes declare, before any node runs.

rclpy drops an override it never declared, so without this a misspelled key (``max_actve: 5``),
a key beside ``ros__parameters`` instead of under it, a section for no node of the suite
(``/**/blimp_learner:``) or another node's file all ran on the defaults without a word. Here:

- an unknown key is an error naming it and the closest declared name (difflib);
- so is a key outside ``ros__parameters``, a key with no value, a section that matches no node
  of the suite, and a file with no section for the node it is given to;
- a file with no parameters at all (empty, or every line commented) is a warning that the node
  runs on its defaults.

Every section is checked against its own node's declaration (a file may hold several nodes'
sections); keys of a section for every node (``/**``) against all the nodes'. Errors are
ParamsFileError with the file and line; warnings are returned.
"""
import difflib
from pathlib import Path
from typing import Callable, Dict, Iterable, List, Set, Union

from blimp_learning.params.params_file import ParamsFileError, load_with_lines

PARAMETERS = 'ros__parameters'
#: Parameters rclpy declares on every node, and the prefix of its QoS overrides.
ROS_BUILTIN = frozenset({'use_sim_time', 'start_type_description_service'})
ROS_BUILTIN_PREFIX = 'qos_overrides.'
WILDCARDS = ('*', '**')


def section_node(key: str) -> str:
    """The node name a section key ends in (``/**/blimp_sim_node`` → ``blimp_sim_node``; ``/**`` → ``**``)."""
    return str(key).rstrip('/').rsplit('/', 1)[-1]


def applies_to(key: str, node: str) -> bool:
    """Whether the section ``key`` applies to the node named ``node`` (in some namespace)."""
    return section_node(key) in (node, *WILDCARDS)


def _closest(name: str, names: Iterable[str]) -> str:
    """'; did you mean X?' for the declared name X closest to ``name`` (case aside), or ''."""
    by_lower = {n.lower(): n for n in sorted(names)}
    match = difflib.get_close_matches(name.lower(), list(by_lower), n=1, cutoff=0.6)
    return f'; did you mean {by_lower[match[0]]}?' if match else ''


def unknown_parameter(name: str, names: Set[str], renamed: Dict[str, str], node: str) -> str:
    """Why ``name`` is not a parameter of ``node`` (which declares ``names``); '' if it is one."""
    if name in names or name in ROS_BUILTIN or name.startswith(ROS_BUILTIN_PREFIX):
        return ''
    if name in renamed:
        return f'parameter {name}: renamed {renamed[name]}'
    group = sorted(n for n in names if n.startswith(name + '.'))
    if group:
        return f'{name}: a group of parameters of {node} ({", ".join(group[:3])}, ...), not a value'
    return f'{name}: not a parameter of {node}{_closest(name, names)}'


def _flat(params: dict, prefix: tuple = ()):
    for key, value in params.items():
        if isinstance(value, dict) and value:
            yield from _flat(value, prefix + (str(key),))
        else:
            yield prefix + (str(key),), value


def read_keys(node: str) -> tuple:
    """The section keys a reader without a namespace applies to ``node``, in order (``params_file``)."""
    return ('/**', '/**/' + node, node, '/' + node)


def check_file(path: Union[str, Path], node: str, declared: Callable[[str], tuple],
               nodes: Iterable[str], namespaced: bool = False) -> List[str]:
    """Check the params file ``path`` given to ``node``; return its warnings, raise ParamsFileError.

    ``declared(name)`` gives (parameter names, renamed {old: new}) of node ``name``; ``nodes``
    are the names of the suite's nodes (a section must end in one of them or a wildcard).
    ``namespaced``: the reader is rcl, which applies a section of a namespace (``/blimp2/x``) to
    a node in it; the package's own readers apply ``read_keys`` only, so such a section is an error.
    """
    doc, lines = load_with_lines(path)
    nodes = tuple(nodes)

    def fail(keys: tuple, message: str):
        line = lines.get(keys)
        raise ParamsFileError(f'{path}:{line}: {message}' if line else f'{path}: {message}')

    for key, body in doc.items():
        target = section_node(key)
        if target not in (*nodes, *WILDCARDS):
            match = difflib.get_close_matches(target, nodes, n=1)
            hint = f'; did you mean {str(key)[:-len(target)]}{match[0]}?' if match else ''
            fail((key,), f'section {key} matches no node of the suite ({", ".join(nodes)}){hint}')
        reads = ('/**',) if target in WILDCARDS else read_keys(target)
        if not namespaced and key not in reads:
            fail((key,), f'section {key}: a section for a namespace, which this run does not read '
                 f'(it reads {", ".join(reads)}; the nodes started with --params-file read them all)')
        if body is None:
            continue
        if not isinstance(body, dict):
            fail((key,), f'section {key}: expected {PARAMETERS}: with the parameters under it, got {body!r}')
        if target in WILDCARDS:
            names, renamed = set(), {}
            for other in nodes:
                n, r = declared(other)
                names |= set(n)
                renamed.update(r)
            owner = 'any node of the suite'
        else:
            names, renamed = declared(target)
            names, owner = set(names), target
        for inner in body:
            if inner != PARAMETERS:
                hint = (f' (a parameter of {owner}: indent it under {PARAMETERS})' if inner in names
                        else _closest(str(inner), [PARAMETERS, *names]))
                fail((key, inner), f'section {key}: {inner} is outside {PARAMETERS}, where rcl ignores it'
                     + hint)
        params = body.get(PARAMETERS)
        if params is None:
            continue
        if not isinstance(params, dict):
            fail((key, PARAMETERS), f'section {key}: {PARAMETERS} must hold parameter: value lines, '
                 f'got {params!r}')
        for keys, value in _flat(params):
            name = '.'.join(keys)
            why = unknown_parameter(name, names, renamed, owner)
            if why:
                fail((key, PARAMETERS, *keys), why)
            if value is None:
                fail((key, PARAMETERS, *keys), f'parameter {name}: no value after the colon')
    mine = [key for key in doc if applies_to(key, node)]
    if doc and not mine:
        fail((next(iter(doc)),), f'no section for {node}: the file has {", ".join(map(str, doc))} '
             '(another node\'s file?)')
    if not any((doc[key] or {}).get(PARAMETERS) for key in mine):
        return [f'{path}: no parameters for {node}: it runs on its defaults']
    return []
