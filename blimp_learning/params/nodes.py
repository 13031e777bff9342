"""The suite's four nodes and their parameters: the one way a params file becomes a node's settings.

Each node is a config dataclass (``NODES``, imported when first asked for) and the names it
refuses because they were renamed. ``checked_parameters`` reads a params file for a node after
checking it against every declaration (``params.check``); ``node_config`` builds and validates
the node's dataclass from it (``params.build.build_config``). The nodes declare the same
dataclasses (``ros.parameters.declare_config``), so a file means the same to a node, to
``blimp demo``, to the experiments and to ``blimp eval``.
"""
import logging
from functools import lru_cache
from pathlib import Path
from typing import Dict, List, Optional, Tuple, Type, Union

from blimp_learning.params import params_file
from blimp_learning.params.build import build_config, config_warnings, parameter_defaults, refuse_renamed
from blimp_learning.params.check import check_file

log = logging.getLogger(__name__)


def _sim():
    from blimp_learning.params.sim import SimConfig
    return SimConfig, {}


def _learner():
    from blimp_learning.online.config import RENAMED, LearnerNodeConfig
    return LearnerNodeConfig, {old: new for old, (new, _) in RENAMED.items()}


def _controller():
    from blimp_learning.control.config import ControllerConfig
    from blimp_learning.control.lqr import RENAMED
    return ControllerConfig, dict(RENAMED)


def _recorder():
    from blimp_learning.bag.recorder_config import RecorderConfig
    return RecorderConfig, {}


#: Node name -> (its config dataclass, {old parameter name: new name}), as a function.
NODES = {'blimp_sim_node': _sim, 'blimp_learner_node': _learner,
         'blimp_controller_node': _controller, 'blimp_recorder_node': _recorder}


def config_class(node: str) -> Type:
    """The config dataclass of the suite's node ``node``."""
    return NODES[node]()[0]


@lru_cache(maxsize=None)
def declared(node: str) -> Tuple[frozenset, Dict[str, str]]:
    """(the parameter names ``node`` declares, its renamed {old: new})."""
    cls, renamed = NODES[node]()
    return frozenset(parameter_defaults(cls)), renamed


def check(path: Union[str, Path], node: str) -> List[str]:
    """Check a params file given to ``node`` against the declarations; its warnings (ParamsFileError)."""
    return check_file(path, node, declared, NODES)


def checked_parameters(path: Union[str, Path], node: str) -> Tuple[Dict, List[str]]:
    """(``node``'s parameters in the file, flat and normalised; the file's warnings), checked first."""
    warnings = check(path, node)
    return params_file.node_parameters(path, node), warnings


def node_config(path: Optional[Union[str, Path]], node: str, values: Optional[Dict] = None,
                warn=log.warning):
    """``node``'s validated config from a params file (None: the defaults), ``values`` overriding.

    The file is checked (``check``) and each of its and the config's warnings handed to ``warn``.
    Errors: ParamsFileError for the file, ConfigError for a value (both name the parameter).
    """
    values_in_file, warnings = checked_parameters(path, node) if path is not None else ({}, [])
    merged = {**values_in_file, **(values or {})}
    refuse_renamed(merged, declared(node)[1])
    config = build_config(config_class(node), merged)
    for message in warnings + config_warnings(config):
        warn(message)
    return config


def loop_warnings(learner, controller) -> List[str]:
    """Settings of one loop's learner and controller that disagree but run (where both are known).

    The controller's ``runup.nominal_authority`` is the nominal model's ḣ change per period at
    a = 1: the learner's prior_B ḣ entry (both are dt·k_T/m_eff), so a dt changed in one is seen.
    """
    B0 = learner.prior()[1]
    authority = controller.runup.nominal_authority
    if B0.shape != (2, 1) or abs(authority - B0[1, 0]) <= 0.1 * abs(B0[1, 0]):
        return []
    return [f'parameter runup.nominal_authority: {authority:g}, but the learner\'s prior_B ḣ entry (the '
            f'same ḣ change per period at a = 1) is {B0[1, 0]:g}: set both for one dt and blimp']
