"""Every parameter of every shipped YAML file, edited as a user would: a clean start or one named error.

Each value is replaced in turn by an int for a double, a list mixing ints and floats, a list of
the wrong length, NaN, a negative and a huge value (and the wrong type for text and switches).
The edited file goes through the path a run takes (``params_file`` → rclpy parameters → the
node's declaration and validation): the node starts, or it raises its config error naming that
parameter; never another exception. A sample of the same edits runs through ``blimp demo
--config-dir`` and the entry points: exit 0, or exit 1 with one line naming the parameter, no
traceback, within the stated timeouts.
"""
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from blimp_learning.apps import cli
from blimp_learning.bag.writer import BagWriteError
from blimp_learning.params import params_file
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
        out = [('nan', math.nan), ('negative', -abs(value) - 1), ('huge', HUGE),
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
            ('nan', [math.nan] + list(value[1:])), ('negative', [-abs(v) - 1 for v in value]),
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


@pytest.mark.timeout(PROCESS_TIMEOUT + 30)
def test_a_sample_of_edits_through_the_entry_points(ros_domain, tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    procs = {}
    for exe, (file, values, _) in ENTRY_SAMPLE.items():
        text = (ROOT / 'config' / file).read_text()
        for name, value in values.items():
            text = with_value(text, name, value)
        path = tmp_path / f'{exe}.yaml'
        path.write_text(text)
        procs[exe] = subprocess.Popen([str(BIN / exe), '--ros-args', '--params-file', str(path)], env=env,
                                      cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for exe, proc in procs.items():
        _, err = proc.communicate(timeout=PROCESS_TIMEOUT)
        lines = [line for line in err.splitlines() if line.strip()]
        assert proc.returncode == 1 and 'Traceback' not in err, (exe, err)
        assert len(lines) == 1 and named(ENTRY_SAMPLE[exe][2], lines[0]), (exe, err)
