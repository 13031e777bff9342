"""How a recorded run was configured: from its params files or from what its nodes recorded.

The learner's settings come from its params file or, preferably, from the JSON its
/diagnostics status carried (``recorded_config``), so that ``blimp eval`` re-runs the learner
the robot ran (docs/architecture.md §8). No rclpy.
"""
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Optional, Union

import numpy as np

from blimp_learning.bag.recorded import Run
from blimp_learning.control.config import ControllerConfig
from blimp_learning.control.lqr import DEFAULT_TOLERANCE
from blimp_learning.online.config import LearnerConfig, LearnerNodeConfig, renamed_settings
from blimp_learning.params import nodes
from blimp_learning.params.build import ConfigError, build_config, config_values, parameter_defaults
from blimp_learning.params.params_file import ParamsFileError, flat
from blimp_learning.params.sim import SimConfig

LEARNER_STATUS = 'blimp_learning/learner'
CONTROLLER_STATUS = 'blimp_learning/controller'
SIM_STATUS = 'blimp_sim/physics'   # the sim node's settings (its PHYSICS_STATUS)
log = logging.getLogger(__name__)


class EvalError(ValueError):
    """A configuration or bag the evaluation cannot use; the message is one line."""


@dataclass
class RunSettings:
    """How the recorded run was configured: learner settings plus node-only periods.

    ``controller``: the controller's settings (its box), ``tolerance`` theirs.
    """

    learner: LearnerConfig
    retrain_period: float = 2.5
    dt_tolerance: float = 0.2
    tolerance: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_TOLERANCE))
    controller: ControllerConfig = field(default_factory=ControllerConfig)


def _warn(message: str) -> None:
    log.warning(f'warning: {message}')


def node_config(path: Union[str, Path], node: str, values: Optional[dict] = None):
    """``node``'s config from its params file, read, checked and validated as the node does it.

    ``values`` override the file's. EvalError names the file and the parameter.
    """
    try:
        return nodes.node_config(path, node, values, warn=_warn)
    except ParamsFileError as exc:
        raise EvalError(str(exc)) from None
    except ConfigError as exc:
        raise EvalError(f'{path}: {exc}') from None


def recorded_node_config(config_cls, values: dict, source: str):
    """A node's config from the settings it recorded (JSON of its /diagnostics), validated.

    Names the run no longer knows (settings since removed) are left out; nested groups
    (``runup: {...}``) are read as dotted names.
    """
    known = set(parameter_defaults(config_cls))
    try:
        return build_config(config_cls, {k: v for k, v in flat(values).items() if k in known})
    except ConfigError as exc:
        raise EvalError(f'{source}: {exc}') from None


def load_settings(learner_yaml, controller_yaml=None, rule: Optional[str] = None,
                  seed: Optional[int] = None, recorded: Optional[dict] = None,
                  recorded_controller: Optional[dict] = None) -> RunSettings:
    """RunSettings from the learner's (and controller's) params files, ``rule``/``seed`` overriding.

    ``recorded``: the learner's settings as its /diagnostics carried them (``recorded_config``),
    used instead of ``learner_yaml``; ``recorded_controller`` likewise (``recorded_controller_config``)
    instead of ``controller_yaml``.
    """
    changes = {k: v for k, v in (('rule', rule), ('seed', seed)) if v is not None}
    if recorded is None:
        config = node_config(learner_yaml, 'blimp_learner_node', changes)
    else:
        source = 'the recorded learner config'
        try:   # runs recorded before a rename carry the old name (``target: prior``)
            values = renamed_settings(recorded)
        except ValueError as exc:
            raise EvalError(f'{source}: {exc}') from None
        config = recorded_node_config(LearnerNodeConfig, {**values, **changes}, source)
    settings = RunSettings(config.learner_settings(), config.retrain_period, config.dt_tolerance)
    if recorded_controller is not None:
        settings.controller = recorded_node_config(ControllerConfig, recorded_controller,
                                                   'the recorded controller config')
    elif controller_yaml is not None:
        settings.controller = controller_settings(controller_yaml)
    settings.tolerance = np.asarray(settings.controller.tolerance, dtype=float)
    return settings


def controller_settings(controller_yaml) -> ControllerConfig:
    """The controller node's settings in a params file, converted and validated as the node does.

    A parameter the file leaves out has the node's default; a value the node would refuse at
    start-up (a wrong type, size or range, a run-up setting under its old name, an unknown key)
    is an EvalError naming the file and the parameter.
    """
    return node_config(controller_yaml, 'blimp_controller_node')


def with_changes(config: LearnerConfig, **changes) -> LearnerConfig:
    """A new, validated LearnerConfig: ``config``'s settings with ``changes`` (parameter values) applied.

    Built as every config is (``build_config``): a change is converted and refused as the node
    would (ConfigError naming it).
    """
    return build_config(LearnerConfig, {**config_values(config), **changes})


def sim_model_from_yaml(path):
    """The BlimpHeave model of a sim params file (its preset, then its physics overrides)."""
    return node_config(path, 'blimp_sim_node').model()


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
    d = run.diagnostics
    text = next((dict(values).get('config') for name, values in zip(d.name, d.values, strict=True)
                 if name == SIM_STATUS), None)
    if not text:
        return None
    source = 'the sim settings recorded in the bag'
    try:
        params = json.loads(text)
        physics = {k: params[k] for k in ('preset', *SimConfig.physics_names()) if k in params}
    except (ValueError, TypeError) as exc:
        raise EvalError(f'{source} do not make a model: {exc}') from None
    return recorded_node_config(SimConfig, physics, source).model()


def recorded_config(run: Run, status_name: str = LEARNER_STATUS) -> Optional[dict]:
    """A node's settings from its last /diagnostics status (the learner's by default), or None.

    The status carries them as JSON under ``config``; a status without it, or a value that does
    not parse, gives None.
    """
    text = learner_status(run, status_name).get('config')
    try:
        values = json.loads(text) if text else None
    except ValueError:
        return None
    return values if isinstance(values, dict) else None


def recorded_controller_config(run: Run) -> Optional[dict]:
    """The controller node's settings from its last /diagnostics status, or None (``recorded_config``)."""
    return recorded_config(run, CONTROLLER_STATUS)


def learner_counts(run: Run) -> Dict[str, int]:
    """The learner's own last reported counts (reached, abandoned, transitions...)."""
    out = {}
    for k, v in learner_status(run).items():
        try:
            out[k] = int(v)
        except ValueError:
            pass
    return out
