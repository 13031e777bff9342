"""Multi-output Gaussian processes from process convolutions (DESIGN.md section 4), numpy only."""
from .dynamics_model import DynamicsModel
from .kernel import PARAM_KEYS
from .mogp import MOGP

__all__ = ['MOGP', 'DynamicsModel', 'PARAM_KEYS']
