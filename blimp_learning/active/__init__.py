"""Active learning: information-gain scores, selection rules and the offline learner loop."""
from .gain import information_gain, joint_gain
from .offline import ActiveLearner
from .select import DEFAULT_RULE, RULES, grid_design, select

__all__ = ['information_gain', 'joint_gain', 'select', 'grid_design', 'RULES', 'DEFAULT_RULE',
           'ActiveLearner']
