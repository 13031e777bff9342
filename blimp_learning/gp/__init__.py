"""Multi-output Gaussian processes from process convolutions (docs/architecture.md §5), numpy only."""
from .dynamics_model import DynamicsModel
from .kernel import PARAM_KEYS
from .mean import LinearMean
from .mogp import MOGP

__all__ = ['MOGP', 'DynamicsModel', 'LinearMean', 'PARAM_KEYS']
