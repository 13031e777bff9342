"""Every parameter of every shipped YAML file, edited as a user would: a clean start or one named error.

Each value is replaced in turn by an int for a double, a list mixing ints and floats, a list of
the wrong length, NaN, infinity, a negative and a huge value (and the wrong type for text and
switches). The edited file goes through the path a run takes (``params_file`` → rclpy parameters
→ the node's declaration and validation): the node starts, or it raises its config error naming
that parameter; never another exception. The file itself is checked against the declarations
(in-process, as every reader does it: the demo, the experiments, eval and the entry points): every
key misspelled or moved beside ``ros__parameters``, wrong sections, another node's file, empty
files, YAML errors; and every period that becomes a timer. A sample of the edits runs through
``blimp demo --config-dir`` and the entry points: exit 0 (with a WARN or ERROR naming what is
wrong where that is the answer), or exit 1 with one line naming the parameter, no traceback,
within the stated timeouts.
"""
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from rclpy.parameter import Parameter

from blimp_learning.apps import cli
from blimp_learning.bag.writer import BagWriteError
from blimp_learning.params import nodes, params_file
from blimp_learning.params.params_file import ParamsFileError
from blimp_learning.ros.controller_node import ControllerNode
from blimp_learning.ros.learner_node import LearnerNode
from blimp_learning.ros.parameters import ConfigError
from blimp_learning.ros.recorder_node import RecorderNode
from blimp_learning.ros.sim_node import BlimpSimNode, SimConfigError, parameter_overrides_from_yaml

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SETS = [ROOT / 'config', ROOT / 'config' / 'paper']
FILES = {'sim.yaml': ('blimp_sim_node', BlimpSimNode), 'learner.yaml': ('blimp_learner_node', LearnerNode),
         'controller.yaml': ('blimp_controller_node', ControllerNode),
         'recorder.yaml': ('blimp_recorder_node', RecorderNode)}
CONFIG_ERRORS = (ConfigError, SimConfigError, BagWriteError, ParamsFileError)
HUGE = 1e6
DEMO_TIMEOUT = 120      # wall s per demo run (a 10 s simulated run takes about 2 here)
PROCESS_TIMEOUT = 60    # wall s per entry point


def edits(value):
    """(label, edited value) pairs for one parameter value."""
    if isinstance(value, bool):
        return [('int for a switch', 1), ('text for a switch', 'yes')]
    if isinstance(value, str):
        return [('number for text', 3), ('list for text', [value, value])]
    if isinstance(value, (int, float)):
        out = [('nan', math.nan), ('inf', math.inf), ('negative', -abs(value) - 1), ('huge', HUGE),
               ('wrong length', [value, value])]
        if isinstance(value, float):
            out.append(('int for a double', int(round(value)) if math.isfinite(value) else 1))
        else:
            out += [('double for an int', float(value)), ('fraction for an int', value + 0.5),
                    ('huge', int(HUGE))]
        return out
    if value and all(isinstance(v, str) for v in value):
        return [('unknown entry', ['/nope']), ('type typo', [f'{value[0]}:std_msgs/msg/Strin']),
                ('empty', []), ('mixed kinds', [value[0], 3])]
    rounded = [int(round(v)) for v in value]
    return [('mixed list', rounded[:1] + [float(v) for v in value[1:]]), ('ints for doubles', rounded),
            ('wrong length', list(value) + [value[-1]]), ('too short', list(value[:1])),
            ('nan', [math.nan] + list(value[1:])), ('inf', [math.inf] + list(value[1:])),
            ('negative', [-abs(v) - 1 for v in value]),
            ('huge', [HUGE] + list(value[1:]))]


def named(name: str, message: str) -> bool:
    return re.search(rf"(?<![\w.]){re.escape(name)}(?!\w)", message) is not None


@pytest.mark.timeout(300)
@pytest.mark.parametrize('folder,file', [(f, n) for f in SETS for n in FILES],
                         ids=[f'{f.relative_to(ROOT)}/{n}' for f in SETS for n in FILES])
def test_every_parameter_edit_starts_the_node_or_names_the_parameter(ros_context, tmp_path, folder, file):
    node_name, factory = FILES[file]
    params = params_file.node_parameters(folder / file, node_name)   # nested ones as runup.scale
    walked = refused = 0
    for name, value in params.items():
        for label, edited in edits(value):
            case = tmp_path / f'{name}_{walked}'
            case.mkdir()
            changed = {**params, name: edited}
            if file == 'recorder.yaml' and name != 'output_dir':
                changed['output_dir'] = str(case / 'bag')
            if name in ('model_path', 'load_path') and isinstance(edited, str):
                changed[name] = str(case / edited)
            path = case / file
            path.write_text(yaml.safe_dump({node_name: {'ros__parameters': changed}}))
            kwargs = {'start_timer': False} if factory is BlimpSimNode else {}
            node = None
            try:
                node = factory(context=ros_context, parameter_overrides=parameter_overrides_from_yaml(
                    path, node_name), **kwargs)
            except CONFIG_ERRORS as exc:
                refused += 1
                assert named(name, str(exc)), (file, name, label, edited, str(exc))
            finally:
                if node is not None:
                    if hasattr(node, 'close_bag'):
                        node.close_bag()
                    node.destroy_node()
            walked += 1
    assert walked >= 2 * len(params) and refused > 0


# (file, parameter, value as YAML text, True: a clean run, False: exit 1 naming it)
DEMO_SAMPLE = [
    ('learner.yaml', 'x_lo', '[-1, -0.6, -1]', True),
    ('learner.yaml', 'prior_B', '[5e-3, 0.04]', True),
    ('controller.yaml', 'Q', '[10, 1.0]', True),
    ('recorder.yaml', 'flush_period', '1', True),
    ('recorder.yaml', 'chunk_size', '262144.0', True),
    ('sim.yaml', 'process_noise_std', '[0, 0.005]', True),
    ('recorder.yaml', 'topics', '[/blimp/state, "/x:std_msgs/msg/Strin"]', False),
    ('recorder.yaml', 'queue_depth', '0', False),
    ('sim.yaml', 'substeps', '100000', False),
    ('sim.yaml', 'preset', '3', False),
    ('sim.yaml', 'seed', 'abc', 'overridden'),         # the demo sets these itself, and says so
    ('sim.yaml', 'real_time_factor', '-1', 'overridden'),
    ('learner.yaml', 'x_hi', '[.inf, 0.6, 1.0]', False),
    ('learner.yaml', 'prior_A', '[1.0, .nan, 0.0, 1.0]', False),
    ('learner.yaml', 'restarts', '-1', False),
    ('learner.yaml', 'prior_B', '[0, 0]', False),
    ('learner.yaml', 'x_lo', '[-1.0, -0.6, -1.0, -1.0]', False),
    ('controller.yaml', 'runup.nominal_authority', '.nan', False),
    ('sim.yaml', 'k_T', '1e6', None),        # starts; diverges once the thrust is on: exit 1 naming it
    # Issue 27: tracebacks at create_timer, silently wrong runs, misdescribing messages.
    ('learner.yaml', 'retrain_period', '.inf', False),
    ('learner.yaml', 'retrain_period', '1e12', False),
    ('controller.yaml', 'diagnostics_period', '.inf', False),
    ('learner.yaml', 'source_check_period', '.inf', False),
    ('learner.yaml', 'x_hi', '[1e308, 0.6, 1.0]', False),
    ('learner.yaml', 'n_candidates', '1', False),
    ('controller.yaml', 'Q', '[.nan, 1.0]', False),
    ('learner.yaml', 'seed', '1.5', 'overridden'),     # the demo's --seed replaces it, and says so
    # Non-finite but valid: a clean run, or a WARN naming what the value means.
    ('learner.yaml', 'target_timeout', '.inf', True),
    ('controller.yaml', 'model_timeout', '.inf', True),
    ('sim.yaml', 'warn_period', '.inf', True),
    ('learner.yaml', 'save_period', '.inf', True),
    ('sim.yaml', 'tau_m', '2.0', 'warn'),
    ('learner.yaml', 'dt', '0.2', 'warn'),           # the prior's dt: WARN; the stream's period: ERROR
    ('sim.yaml', 'L0', '-0.5', 'error'),             # every fit fails: the learner says it cannot learn
]


def with_value(text: str, name: str, value: str) -> str:
    """The YAML text with parameter ``name``'s line set to ``value`` (as a user edits it).

    A dotted name (``runup.scale``) is the key of its last part (the only one of that name here).
    """
    key = name.rsplit('.', 1)[-1]
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.strip().startswith(f'{key}:'):
            indent = line[:len(line) - len(line.lstrip())]
            lines[i] = f'{indent}{key}: {value}'
            while i + 1 < len(lines) and lines[i + 1].strip().startswith('- '):
                del lines[i + 1]          # a block list (recorder topics)
            return '\n'.join(lines) + '\n'
    raise AssertionError(f'{name} not in the file')


@pytest.mark.timeout(DEMO_TIMEOUT * len(DEMO_SAMPLE))
def test_a_sample_of_edits_through_blimp_demo(ros_domain, tmp_path, monkeypatch, capfd):
    monkeypatch.setenv('ROS_DOMAIN_ID', str(ros_domain))
    for k, (file, name, value, clean) in enumerate(DEMO_SAMPLE):
        folder = tmp_path / f'case{k}'
        folder.mkdir()
        for other in FILES:
            text = (ROOT / 'config' / other).read_text()
            (folder / other).write_text(with_value(text, name, value) if other == file else text)
        rc = cli.main(['demo', '--config-dir', str(folder), '--duration', '10', '--progress', '100',
                       '--output', str(folder / 'bag')])
        err = capfd.readouterr().err
        assert 'Traceback' not in err, (file, name, value, err)
        ours = [line for line in err.splitlines() if line.startswith('blimp demo: ')
                and not line.startswith(('blimp demo: overriding', 'blimp demo: 10 simulated s'))]
        if clean == 'overridden':
            assert rc == 0 and not ours, (file, name, value, err)
            said = f'blimp demo: overriding {file} {name}: '
            assert any(line.startswith(said) for line in err.splitlines()), (file, name, err)
        elif clean == 'warn':
            assert rc == 0 and not ours, (file, name, value, err)
            assert any('[WARN]' in line and named(name, line) for line in err.splitlines()), (file, name, err)
        elif clean == 'error':
            assert rc == 0 and not ours, (file, name, value, err)
            assert any('[ERROR]' in line and 'cannot learn: ' in line for line in err.splitlines()), err
        elif clean is True or (clean is None and rc == 0):
            assert rc == 0 and not ours, (file, name, value, err)
        else:
            assert rc == 1 and len(ours) == 1 and named(name, ours[0]), (file, name, value, err)


ENTRY_SAMPLE = {   # entry point: (file, {parameter: YAML text}, the parameter the one line must name)
    'blimp_sim_node': ('sim.yaml', {'process_noise_std': '[0, 0.005]', 'dt': '-1'}, 'dt'),
    'blimp_learner_node': ('learner.yaml', {'x_lo': '[-1, -0.6, -1]', 'restarts': '-1'}, 'restarts'),
    'blimp_controller_node': ('controller.yaml', {'Q': '[10, 1.0]', 'x_hi': '[1.0, .inf, 1.0]'}, 'x_hi'),
    'blimp_recorder_node': ('recorder.yaml', {'chunk_size': '262144.0',
                                              'topics': '["/x:std_msgs/msg/Strin"]'}, 'topics'),
}


def check_runs(tmp_path) -> dict:
    """Entry-point runs of the params-file check: (arguments, the text of its one line; '': it runs)."""
    learner = (ROOT / 'config' / 'learner.yaml').read_text()
    (tmp_path / 'typo.yaml').write_text(learner.replace('    max_active:', '    max_actve:'))
    (tmp_path / 'empty.yaml').write_text('# every line commented\n')
    return {
        'typo': (['blimp_learner_node', '--params-file', tmp_path / 'typo.yaml'],
                 'typo.yaml:21: max_actve: not a parameter of blimp_learner_node; did you mean max_active?'),
        'other node': (['blimp_sim_node', '--params-file', ROOT / 'config' / 'learner.yaml'],
                       'no section for blimp_sim_node: the file has /**/blimp_learner_node'),
        'empty': (['blimp_recorder_node', '--params-file', tmp_path / 'empty.yaml', '-p',
                   f'output_dir:={tmp_path / "bag"}'], ''),
    }


@pytest.mark.timeout(PROCESS_TIMEOUT + 30)
def test_a_sample_of_edits_through_the_entry_points(ros_domain, tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    runs = {}
    for exe, (file, values, name) in ENTRY_SAMPLE.items():
        text = (ROOT / 'config' / file).read_text()
        for param, value in values.items():
            text = with_value(text, param, value)
        path = tmp_path / f'{exe}.yaml'
        path.write_text(text)
        runs[exe] = ([exe, '--params-file', path], name)
    runs.update(check_runs(tmp_path))   # the params file checked before rclpy reads it
    procs = {k: subprocess.Popen([str(BIN / exe), '--ros-args', *map(str, args)], env=env, cwd=tmp_path,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k, ((exe, *args), _) in runs.items()}
    for label, proc in procs.items():
        expected = runs[label][1]
        if not expected:
            assert _wait_for(tmp_path / 'bag', proc)   # recording: then a stop
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=PROCESS_TIMEOUT)
        assert 'Traceback' not in err, (label, err)
        lines = [line for line in err.splitlines() if line.strip()]
        if label in ENTRY_SAMPLE:
            assert proc.returncode == 1 and len(lines) == 1 and named(expected, lines[0]), (label, err)
        elif expected:
            assert proc.returncode == 1 and len(lines) == 1 and expected in lines[0], (label, err)
        else:
            assert proc.returncode == 0, err
            warning = 'empty.yaml: no parameters for blimp_recorder_node: it runs on its defaults'
            assert any('[WARN]' in line and warning in line for line in lines), err


def test_an_entry_points_arguments_are_checked_as_its_files_are(tmp_path):
    from blimp_learning.ros.node_main import checked_arguments
    with pytest.raises(ParamsFileError, match=r'^-p r:=\[100.0\]: r: not a parameter of '
                                              r'blimp_controller_node; did you mean R\?$'):
        checked_arguments(['x', '--ros-args', '-p', 'r:=[100.0]'], 'blimp_controller_node')
    path = write(tmp_path / 'ns.yaml', {'/blimp2/blimp_learner_node': {'ros__parameters': {'dt': 0.25}}})
    assert checked_arguments(['x', '--ros-args', '--params-file', str(path)], 'blimp_learner_node') == []
    path = write(tmp_path / 'renamed.yaml', {'/**/learner2': {'ros__parameters': {'dt': 0.25}}})
    assert checked_arguments(['x', '--ros-args', '-r', '__node:=learner2', '--params-file', str(path)],
                             'blimp_learner_node') == []
    path = write(tmp_path / 'typo.yaml', {'/**/learner2': {'ros__parameters': {'dtt': 0.25}}})
    with pytest.raises(ParamsFileError, match='dtt: not a parameter of learner2; did you mean dt?'):
        checked_arguments(['x', '--ros-args', '--remap', '__node:=learner2', '--params-file', str(path)],
                          'blimp_learner_node')
    assert checked_arguments(['x'], 'blimp_learner_node') == []


def _wait_for(path: Path, proc, timeout: float = PROCESS_TIMEOUT) -> bool:
    """Wait until ``path`` exists (the recorder opened its bag) or the process ended."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None and not path.exists():
        time.sleep(0.1)
    return path.exists()


# --- the params file against what the nodes declare (in-process: the check every reader runs) ---

NODE_OF = {node: file for file, (node, _) in FILES.items()}


def nested(flat: dict) -> dict:
    """``{'runup.scale': 1}`` → ``{'runup': {'scale': 1}}``, as a user writes a params file."""
    out = {}
    for name, value in flat.items():
        *groups, leaf = name.split('.')
        section = out
        for group in groups:
            section = section.setdefault(group, {})
        section[leaf] = value
    return out


def write(path: Path, doc) -> Path:
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
    return path


def misspelled(name: str) -> str:
    """A typo of the parameter's last part: a letter left out (``max_actve``), or one doubled."""
    *groups, leaf = name.split('.')
    leaf = leaf[:-3] + leaf[-2:] if len(leaf) >= 4 else leaf + leaf[-1]
    return '.'.join([*groups, leaf])


def refused(path, node) -> str:
    """The one-line ParamsFileError of the file given to ``node``, as the demo reads it."""
    with pytest.raises(ParamsFileError) as err:
        parameter_overrides_from_yaml(path, node)
    message = str(err.value)
    assert '\n' not in message and message.startswith(str(path)), message
    return message


@pytest.mark.parametrize('folder', SETS, ids=['config', 'config/paper'])
def test_every_misspelled_or_misplaced_key_is_an_error_with_the_closest_name(tmp_path, folder):
    walked = 0
    for file, (node, _) in FILES.items():
        params = params_file.node_parameters(folder / file, node)
        for name in params:
            typo = misspelled(name)
            path = write(tmp_path / f'{walked}.yaml', {f'/**/{node}': {'ros__parameters': nested(
                {**{k: v for k, v in params.items() if k != name}, typo: params[name]})}})
            message = refused(path, node)
            assert f': {typo}: not a parameter of {node}; did you mean {name}?' in message, message
            walked += 1
            if '.' not in name:   # one level up: beside ros__parameters, where rcl ignores it
                path = write(tmp_path / f'{walked}.yaml', {f'/**/{node}': {
                    'ros__parameters': nested({k: v for k, v in params.items() if k != name}),
                    name: params[name]}})
                message = refused(path, node)
                assert f'{name} is outside ros__parameters' in message and 'indent it under' in message
                walked += 1
    assert walked > 150


def test_sections_and_files_for_no_node_or_another_node_are_errors(tmp_path):
    learner = params_file.load(ROOT / 'config' / 'learner.yaml')['/**/blimp_learner_node']
    cases = [   # (section key, body, the text the error must hold)
        ('/**/blimp_learner', learner, 'section /**/blimp_learner matches no node of the suite'
                                       ' (blimp_sim_node, blimp_learner_node, blimp_controller_node, '
                                       'blimp_recorder_node); did you mean /**/blimp_learner_node?'),
        ('blimp_lerner_node', learner, 'did you mean blimp_learner_node?'),
        ('/**/blimp_learner_node', {'ros_parameters': learner['ros__parameters']},
         'ros_parameters is outside ros__parameters, where rcl ignores it; did you mean ros__parameters?'),
        ('/**/blimp_learner_node', 5, 'section /**/blimp_learner_node: expected ros__parameters:'),
        ('/**/blimp_learner_node', {'ros__parameters': [1, 2]}, 'ros__parameters must hold parameter: value'),
        # The demo's nodes are at the root: a namespace's section would be left out without a word.
        ('/blimp2/blimp_learner_node', learner, 'a section for a namespace, which this run does not read'),
    ]
    for k, (key, body, text) in enumerate(cases):
        message = refused(write(tmp_path / f'{k}.yaml', {key: body}), 'blimp_learner_node')
        assert text in message, (key, message)
    # Another node's file: `blimp_sim_node --params-file learner.yaml` ran on the sim's defaults.
    for file, (node, _) in FILES.items():
        for other, (other_node, _) in FILES.items():
            if other != file:
                message = refused(ROOT / 'config' / other, node)
                assert f'no section for {node}: the file has /**/{other_node}' in message
    # One file for the whole suite is fine: each node takes its own section, each checked by its own.
    combined = {}
    for file in FILES:
        combined.update(params_file.load(ROOT / 'config' / file))
    path = write(tmp_path / 'all.yaml', combined)
    for file, (node, _) in FILES.items():
        assert {p.name for p in parameter_overrides_from_yaml(path, node)} == set(
            params_file.node_parameters(ROOT / 'config' / file, node))
    combined['/**/blimp_sim_node']['ros__parameters']['k_t'] = 0.3
    message = refused(write(tmp_path / 'all_typo.yaml', combined), 'blimp_learner_node')
    assert 'k_t: not a parameter of blimp_sim_node; did you mean k_T?' in message


def test_a_yaml_error_names_the_file_line_and_column(tmp_path):
    head = '/**/blimp_learner_node:\n  ros__parameters:\n'
    path = write(tmp_path / 'bad.yaml', head + '    x_lo: [1, 2\n    dt: 0.2\n')
    assert re.search(r'bad\.yaml:4:\d+: not YAML: ', refused(path, 'blimp_learner_node'))
    path = write(tmp_path / 'tab.yaml', head + '\tdt: 0.2\n')
    assert re.search(r'tab\.yaml:3:1: not YAML: ', refused(path, 'blimp_learner_node'))
    path = write(tmp_path / 'null.yaml', head + '    dt:\n')
    assert refused(path, 'blimp_learner_node').endswith('null.yaml:3: parameter dt: no value after the colon')


def test_an_empty_file_is_a_warning_that_the_defaults_are_used(ros_context, tmp_path, capfd):
    commented = ''.join(f'# {line}\n' for line in (ROOT / 'config' / 'learner.yaml').read_text().splitlines())
    variants = {'empty': '', 'comments': '# nothing here\n', 'commented': commented,
                'no parameters': '/**/{node}:\n  ros__parameters:\n', 'bare section': '/**/{node}:\n'}
    for label, text in variants.items():
        for file, (node, _) in FILES.items():
            path = write(tmp_path / f'{label}_{file}', text.format(node=node))
            values, warnings = nodes.checked_parameters(path, node)
            assert values == {} and warnings == [f'{path}: no parameters for {node}: it runs on its defaults']
    for file, (node, factory) in FILES.items():   # the node starts on its defaults, saying so
        path = write(tmp_path / f'start_{file}', '')
        overrides = parameter_overrides_from_yaml(path, node)
        if factory is RecorderNode:
            overrides.append(Parameter('output_dir', value=str(tmp_path / 'bag')))
        node_ = factory(context=ros_context, parameter_overrides=overrides,
                        **({'start_timer': False} if factory is BlimpSimNode else {}))
        if hasattr(node_, 'close_bag'):
            node_.close_bag()
        node_.destroy_node()
        err = capfd.readouterr().err
        assert '[WARN]' in err and f'{path}: no parameters for {node}: it runs on its defaults' in err


TIMERS = {'learner.yaml': ['retrain_period', 'source_check_period'],
          'controller.yaml': ['diagnostics_period', 'source_check_period'],
          'recorder.yaml': ['flush_period', 'source_check_period'],
          'sim.yaml': ['source_check_period', 'dt']}


def test_every_period_that_becomes_a_timer_is_refused_by_one_rule_naming_it(ros_context, tmp_path):
    # .inf raised OverflowError at create_timer, 1e12 a TypeError from the Timer constructor.
    for file, names in TIMERS.items():
        node, factory = FILES[file]
        for name in names:
            for value in (math.inf, 1e12, 86401.0, -1.0, 1e-10):
                overrides = [Parameter(name, value=value), Parameter('output_dir', value=str(tmp_path / 'b'))]
                with pytest.raises(CONFIG_ERRORS) as err:
                    factory(context=ros_context, parameter_overrides=overrides if file == 'recorder.yaml'
                            else overrides[:1], **({'start_timer': False} if factory is BlimpSimNode else {}))
                assert str(err.value).startswith(f'parameter {name}: the period of a timer: must be finite, '
                                                 'positive'), (file, name, value, str(err.value))
