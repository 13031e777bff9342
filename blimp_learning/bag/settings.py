"""How a recorded run was configured: from its params files or from what its nodes recorded.

The learner's settings come from its params file or, preferably, from the JSON its
/diagnostics status carried (``recorded_config``), so that ``blimp eval`` re-runs the learner
the robot ran (docs/architecture.md §8). No rclpy.
"""
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Optional, Union

import numpy as np

from blimp_learning.bag.run import Run
from blimp_learning.control.config import ControllerConfig
from blimp_learning.control.lqr import DEFAULT_TOLERANCE, RENAMED
from blimp_learning.online.config import LearnerConfig, renamed_settings
from blimp_learning.params import params_file
from blimp_learning.params.build import ConfigError, build_config, refuse_renamed
from blimp_learning.params.params_file import ParamsFileError

LEARNER_STATUS = 'blimp_learning/learner'
SIM_STATUS = 'blimp_sim/physics'   # the sim node's settings (its PHYSICS_STATUS)


class EvalError(ValueError):
    """A configuration or bag the evaluation cannot use; the message is one line."""


@dataclass
class RunSettings:
    """How the recorded run was configured: learner settings plus node-only periods."""

    learner: LearnerConfig
    retrain_period: float = 2.5
    dt_tolerance: float = 0.2
    tolerance: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_TOLERANCE))


def _ros_parameters(path: Union[str, Path], node: str) -> dict:
    """The ``ros__parameters`` of ``node`` (after ``/**``) in a ROS params file, as the nodes read them."""
    try:
        values = params_file.node_parameters(path, node)
    except ParamsFileError as exc:
        raise EvalError(str(exc)) from None
    if not values:
        raise EvalError(f'{path}: no parameters for {node}')
    return values


def load_settings(learner_yaml, controller_yaml=None, rule: Optional[str] = None,
                  seed: Optional[int] = None, recorded: Optional[dict] = None) -> RunSettings:
    """RunSettings from the learner's (and controller's) params files, ``rule``/``seed`` overriding.

    ``recorded``: the learner's settings as its /diagnostics carried them (``recorded_config``),
    used instead of ``learner_yaml``.
    """
    values = _ros_parameters(learner_yaml, 'blimp_learner_node') if recorded is None else recorded
    source = learner_yaml if recorded is None else 'the recorded learner config'
    try:   # runs recorded before a rename carry the old name (``target: prior``)
        values = renamed_settings(values)
    except ValueError as exc:
        raise EvalError(f'{source}: {exc}') from None
    fields = LearnerConfig.__dataclass_fields__
    kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items() if k in fields}
    if rule is not None:
        kwargs['rule'] = rule
    if seed is not None:
        kwargs['seed'] = seed
    try:
        config = LearnerConfig(**kwargs).validate()
    except (TypeError, ValueError) as exc:
        raise EvalError(f'{source}: {exc}') from None
    settings = RunSettings(config, float(values.get('retrain_period', 2.5)),
                           float(values.get('dt_tolerance', 0.2)))
    if controller_yaml is not None:
        settings.tolerance = np.asarray(controller_settings(controller_yaml).tolerance, dtype=float)
    return settings


def controller_settings(controller_yaml) -> ControllerConfig:
    """The controller node's settings in a params file, converted and validated as the node does.

    A parameter the file leaves out has the node's default; a value the node would refuse at
    start-up (a wrong type, size or range, a run-up setting under its old name) is an EvalError
    naming the file and the parameter.
    """
    values = _ros_parameters(controller_yaml, 'blimp_controller_node')
    try:
        refuse_renamed(values, RENAMED)
        return build_config(ControllerConfig, values)
    except ConfigError as exc:
        raise EvalError(f'{controller_yaml}: {exc}') from None


def with_changes(config: LearnerConfig, **changes) -> LearnerConfig:
    """A new LearnerConfig: ``config``'s fields with ``changes`` applied."""
    kwargs = {k: getattr(config, k) for k in LearnerConfig.__dataclass_fields__}
    kwargs.update(changes)
    return LearnerConfig(**kwargs)


def _heave_model(values: dict):
    """The noise-free BlimpHeave of a sim's settings (its preset, then its physics overrides)."""
    from blimp_sim.heave import BlimpHeave
    preset = values.get('preset', 'realistic')
    known = set(BlimpHeave.PRESETS.get(preset, {})) - {'seed'}   # noise-free use: no seed
    return BlimpHeave.from_params({'preset': preset, **{k: v for k, v in values.items() if k in known}})


def sim_model_from_yaml(path):
    """The BlimpHeave model of a sim params file (its preset, then its physics overrides)."""
    from blimp_sim.model import ModelError
    values = _ros_parameters(path, 'blimp_sim_node')
    try:
        return _heave_model(values)
    except ModelError as exc:
        raise EvalError(f'{path}: {exc}') from None


def learner_status(run: Run, status_name: str = LEARNER_STATUS) -> Dict[str, str]:
    """The key-values of the last recorded /diagnostics status of that name ({} if none)."""
    d = run.diagnostics
    for name, values in zip(reversed(d.name), reversed(d.values), strict=True):
        if name == status_name:
            return dict(values)
    return {}


def recorded_sim_model(run: Run):
    """The BlimpHeave the sim ran with, from its first /diagnostics physics status; None if absent.

    The first: a run's test set is the physics it started with (a later status may follow a
    ``ros2 param set``). EvalError if the recorded settings do not make a model.
    """
    from blimp_sim.model import ModelError
    d = run.diagnostics
    text = next((dict(values).get('config') for name, values in zip(d.name, d.values, strict=True)
                 if name == SIM_STATUS), None)
    if not text:
        return None
    try:
        params = json.loads(text)
        return _heave_model({'preset': params['preset'], **params})
    except (ValueError, KeyError, TypeError, AttributeError, ModelError) as exc:
        raise EvalError(f'the sim settings recorded in the bag do not make a model: {exc}') from None


def recorded_config(run: Run) -> Optional[dict]:
    """The learner node's settings from its last /diagnostics status, or None.

    The status carries them as JSON under ``config``; a status without it, or a value that does
    not parse, gives None.
    """
    text = learner_status(run).get('config')
    try:
        values = json.loads(text) if text else None
    except ValueError:
        return None
    return values if isinstance(values, dict) else None


def learner_counts(run: Run) -> Dict[str, int]:
    """The learner's own last reported counts (reached, abandoned, transitions...)."""
    out = {}
    for k, v in learner_status(run).items():
        try:
            out[k] = int(v)
        except ValueError:
            pass
    return out
