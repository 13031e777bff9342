"""Multi-output Gaussian processes from process convolutions (docs/architecture.md §5), numpy only."""
from .dynamics_model import DynamicsModel
from .kernel import PARAM_KEYS
from .mogp import MOGP

__all__ = ['MOGP', 'DynamicsModel', 'PARAM_KEYS']
