"""Public entry to the simulators (docs/architecture.md §10).

from blimp_sim.dynamics import BlimpHeave, CartPole   # step(state, action, rng=None) -> next state
"""
from typing import Any, Mapping

from blimp_sim.box import Box
from blimp_sim.cartpole import CartPole
from blimp_sim.heave import BlimpHeave
from blimp_sim.model import DiscreteModel, ModelError

MODELS = {'blimp': BlimpHeave, 'cartpole': CartPole}

__all__ = ['BlimpHeave', 'CartPole', 'Box', 'DiscreteModel', 'ModelError', 'MODELS', 'make_model']


def make_model(params: Mapping[str, Any]) -> DiscreteModel:
    """A model from a YAML-style dict: ``model`` ('blimp' or 'cartpole'), ``preset``, overrides."""
    d = dict(params)
    name = d.pop('model', 'blimp')
    if name not in MODELS:
        raise ModelError(f"parameter 'model': must be one of {sorted(MODELS)}, got {name!r}")
    return MODELS[name].from_params(d)
