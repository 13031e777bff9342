"""The online learner's settings (the learner node's parameters, SI units) and their validation.

``LearnerConfig`` is what the numpy core needs; ``LearnerNodeConfig`` adds what only the node
needs (its timer's period, the pairer's tolerance, paths).
"""
from dataclasses import dataclass, field, fields
from typing import List

import numpy as np

from blimp_learning.active.select import candidates_needed
from blimp_learning.control.config import N_ACTIONS, N_STATES
from blimp_learning.control.linear import controllable
from blimp_learning.params.rules import box_checks, run_checks, timer_period

# What the model outputs: 'residual' is s' with the nominal linear model (prior_A, prior_B) as the
# GP's mean function, 'delta' s' − s, 'next' s' (the paper).
MODEL_OUTPUTS = ('residual', 'delta', 'next')
# Settings renamed since runs were recorded: old name -> (new name, old value -> new value).
RENAMED = {'target': ('model_output', {'prior': 'residual'})}
#: Candidates per selection at most: alc's (200, m, n, m) covariances are 6.4 GB at a million.
MAX_CANDIDATES = 100_000
RULES = ('paper', 'joint', 'alc', 'mi', 'random', 'grid', 'flight', 'default')
DATA = ('all', 'active')
#: Settings read at each use, so a change applies from the next cycle; the others build the
#: box, random source, buffer and model at construction and are fixed for its lifetime.
RECONFIGURABLE = frozenset({'rule', 'targets_per_cycle', 'n_candidates', 'n_initial', 'refit_every',
                            'full_fit_growth', 'gain_threshold', 'reach_tolerance', 'target_timeout',
                            'max_active', 'coverage_per_cycle', 'guard', 'guard_z', 'change_threshold',
                            'learning', 'goal_timeout'})


def renamed_settings(values: dict) -> dict:
    """A copy of learner settings by name with the names and values of RENAMED brought up to date.

    ValueError if a setting is given under both its old and its new name.
    """
    out = dict(values)
    for old, (new, value_map) in RENAMED.items():
        if old in out:
            if new in out:
                raise ValueError(f'parameter {old}: renamed {new}, and both are given')
            value = out.pop(old)
            out[new] = value_map.get(value, value) if isinstance(value, str) else value
    return out


@dataclass
class LearnerConfig:
    """Settings of the online learner (the learner node's parameters, in SI units).

    ``x_lo``/``x_hi`` bound the state-action box [s, a] that candidates come from;
    ``reach_tolerance`` is the fraction of each box side within which a transition counts as
    having reached the target; ``prior_A``/``prior_B`` the bootstrap linear model.
    """

    dt: float = 0.25
    x_lo: tuple = (-1.0, -0.6, -1.0)
    x_hi: tuple = (1.0, 0.6, 1.0)
    n_actions: int = 1
    rule: str = 'paper'          # measured best online (docs/results/online); 'default' is select's (ALC)
    targets_per_cycle: int = 1
    n_candidates: int = 1000
    n_initial: int = 4
    refit_every: int = 8
    full_fit_growth: float = 2.0
    gain_threshold: float = 0.0
    reach_tolerance: float = 0.1
    target_timeout: float = 15.0
    max_active: int = 200
    buffer_size: int = 20000
    model_output: str = 'residual'   # what the GP learns: MODEL_OUTPUTS
    noise_floor: float = 0.01   # lower bound of the fitted noise std: the sensor's noise
    length_floor: float = 0.3   # GP length scales ≥ this fraction of each box side (0: the GP's own)
    amplitude_floor: float = 0.4   # each output's own GP amplitude ≥ this fraction of its residual's std
    action_length_ceiling: float = 1.0   # action inputs' GP length scales ≤ this × their range (0: none)
    restarts: int = 2
    seed: int = 0
    prior_A: tuple = (1.0, 0.25, 0.0, 1.0)   # row-major n×n
    prior_B: tuple = (0.0049, 0.04)          # row-major n×m (zero-order hold, config/learner.yaml)
    data: str = 'all'            # 'all': every accepted transition informs the posterior; 'active'
    window: int = 2400           # transitions in the posterior: the newest (older ones forgotten)
    exact_max: int = 300         # exact conditioning up to this many transitions, sparse beyond
    n_inducing: int = 64         # inducing inputs of the sparse posterior: spread out over the active set
    coverage_per_cycle: int = 2  # new transitions admitted to the active set per cycle for coverage
    guard: bool = True           # per output, the nominal model until the GP predicts better
    guard_z: float = 1.0         # standard errors below the slope the guard's weight is taken at
    change_threshold: float = 6.0   # the change detector's CUSUM threshold, block std devs (0: off)
    previous_action: bool = False   # the previous period's command as a model input: x = [s, a_prev, a]
    viable_targets: bool = True     # ask only for targets the blimp can reach and stop from in the box
    learning: bool = True           # False: publish the nominal model only (no fit; the baseline)
    goal_timeout: float = 300.0     # s after a goal's newest message that it ends (0: never; online.goals)

    def validate(self) -> 'LearnerConfig':
        """Raise ValueError naming the first bad setting; return self.

        Checks run in order and each only once the ones before it hold (a box of the wrong
        size is blamed on the box, not on the prior sized from it).
        """
        lo, hi = np.ravel(np.asarray(self.x_lo, float)), np.ravel(np.asarray(self.x_hi, float))
        n = lo.size - self.n_actions
        A0, B0 = np.asarray(self.prior_A, float), np.asarray(self.prior_B, float)
        checks = [
            ('dt', lambda: 0 < self.dt < np.inf, 'must be positive and finite'),
            ('n_actions', lambda: self.n_actions >= 1, 'must be at least 1'),
            ('x_lo', lambda: n > 0, f'must have more than n_actions ({self.n_actions}) values'),
            ('x_hi', lambda: hi.shape == lo.shape, f'must have as many values as x_lo ({lo.size})'),
            *box_checks(lo, hi, 'candidates come from the box'),
            ('rule', lambda: self.rule in RULES, f'must be one of {", ".join(RULES)}'),
            ('rule', lambda: self.rule != 'flight' or n == 2,
             'flight needs a [position, velocity] state (2 entries)'),
            ('targets_per_cycle', lambda: self.targets_per_cycle >= 1, 'must be at least 1'),
            ('n_candidates', lambda: self.n_candidates >= self.candidates_needed(),
             f'rule {self.rule} picks {self.picks_per_round()} per round (targets_per_cycle '
             f'{self.targets_per_cycle}{f" x {n} outputs" if self.rule == "paper" else ""})'
             + (' besides its reference set' if self.candidates_needed() > self.picks_per_round() else '')
             + f': needs at least {self.candidates_needed()} candidates'),
            ('n_candidates', lambda: self.n_candidates <= MAX_CANDIDATES,
             f'must be at most {MAX_CANDIDATES} (alc and mi hold (200, m, n, m) covariances)'),
            ('n_initial', lambda: self.n_initial >= 2, 'must be at least 2'),
            ('refit_every', lambda: self.refit_every >= 1, 'must be at least 1'),
            ('full_fit_growth', lambda: 1 <= self.full_fit_growth < np.inf, 'must be finite and at least 1'),
            ('gain_threshold', lambda: 0 <= self.gain_threshold < np.inf, 'must be finite and non-negative'),
            ('reach_tolerance', lambda: 0 < self.reach_tolerance <= 1, 'must be in (0, 1]'),
            ('target_timeout', lambda: self.target_timeout > 0, 'must be positive'),
            ('max_active', lambda: self.max_active > self.n_initial, 'must exceed n_initial'),
            ('data', lambda: self.data in DATA, f'must be one of {", ".join(DATA)}'),
            ('window', lambda: self.window >= 1, 'must be at least 1'),
            ('exact_max', lambda: self.exact_max >= 0, 'must be non-negative'),
            ('n_inducing', lambda: self.n_inducing >= 1, 'must be at least 1'),
            ('coverage_per_cycle', lambda: self.coverage_per_cycle >= 0, 'must be non-negative'),
            ('change_threshold', lambda: 0 <= self.change_threshold < np.inf, 'must be finite, ≥ 0 (0: off)'),
            ('guard_z', lambda: 0 <= self.guard_z < np.inf, 'must be finite and non-negative'),
            ('previous_action', lambda: isinstance(self.previous_action, (bool, np.bool_)),
             'must be true or false'),
            ('viable_targets', lambda: isinstance(self.viable_targets, (bool, np.bool_)),
             'must be true or false'),
            ('learning', lambda: isinstance(self.learning, (bool, np.bool_)), 'must be true or false'),
            ('goal_timeout', lambda: 0 <= self.goal_timeout < np.inf, 'must be finite, ≥ 0 (0: never)'),
            ('buffer_size', lambda: self.buffer_size >= 1, 'must be at least 1'),
            ('model_output', lambda: self.model_output in MODEL_OUTPUTS,
             f'must be one of {", ".join(MODEL_OUTPUTS)}'),
            ('noise_floor', lambda: 0 < self.noise_floor < np.inf, 'must be positive and finite'),
            ('length_floor', lambda: 0 <= self.length_floor <= 10, 'must be in [0, 10] (of a box side)'),
            ('action_length_ceiling', lambda: 0 <= self.action_length_ceiling < np.inf,
             'must be finite, ≥ 0 (× the action range; 0: none)'),
            ('amplitude_floor', lambda: 0 <= self.amplitude_floor < 1,
             "must be in [0, 1) (of the residual's std)"),
            ('restarts', lambda: self.restarts >= 0, 'must be non-negative'),
            ('seed', lambda: self.seed >= 0, 'must be non-negative'),
            ('prior_A', lambda: A0.size == n * n, f'must have {n * n} values (row-major {n}x{n})'),
            ('prior_B', lambda: B0.size == n * self.n_actions,
             f'must have {n * self.n_actions} values (row-major {n}x{self.n_actions})'),
            ('prior_A', lambda: bool(np.all(np.isfinite(A0))), 'must be finite'),
            ('prior_B', lambda: bool(np.all(np.isfinite(B0))), 'must be finite'),
            ('prior_B', lambda: controllable(*self.prior()),
             'the nominal model (prior_A, prior_B) is not controllable: the controller cannot steer by it'),
        ]
        run_checks(checks)
        return self

    def picks_per_round(self) -> int:
        """Targets one selection picks: ``targets_per_cycle``, times the outputs for the paper rule."""
        n = len(self.x_lo) - self.n_actions
        return self.targets_per_cycle * (n if self.rule == 'paper' else 1)

    def candidates_needed(self) -> int:
        """The fewest ``n_candidates`` from which the rule can pick a round (``select.candidates_needed``)."""
        if self.rule == 'flight':
            return 1
        return candidates_needed(None if self.rule == 'default' else self.rule, self.picks_per_round())

    def warnings(self) -> List[str]:
        """Settings that run but are likely not meant: a nominal model of another period than dt.

        The nominal [h, ḣ] model of a zero-order hold is A0 = [[1, dt], [0, 1]] and
        B0 = k·[dt²/2, dt]: A0's h-ḣ entry is its period, and 2·B0_h/B0_ḣ too.
        """
        A0, B0 = self.prior()
        if A0.shape != (2, 2):
            return []
        periods = {'prior_A': A0[0, 1]}
        if B0[1, 0] != 0:
            periods['prior_B'] = 2 * B0[0, 0] / B0[1, 0]
        off = {k: v for k, v in periods.items() if not abs(v - self.dt) <= 0.1 * self.dt}
        if not off:
            return []
        return [f'parameter{"s" if len(off) > 1 else ""} {", ".join(off)}: the nominal model is of another '
                f'period ({", ".join(f"{k} {v:.3g} s" for k, v in off.items())}: A0[0,1] = dt, '
                f'B0 = [dt²/2, dt]·k) than parameter dt ({self.dt:g} s); set them for dt {self.dt:g} s']

    def learner_settings(self) -> 'LearnerConfig':
        """A plain LearnerConfig copy of these settings (of a node's config: its learner's part)."""
        return LearnerConfig(**{f.name: getattr(self, f.name) for f in fields(LearnerConfig)})

    def prior(self) -> tuple:
        """(A0 (n, n), B0 (n, m)) of the nominal linear model."""
        n = len(self.x_lo) - self.n_actions
        return (np.reshape(np.asarray(self.prior_A, float), (n, n)),
                np.reshape(np.asarray(self.prior_B, float), (n, self.n_actions)))

    def nominal(self, S, A) -> np.ndarray:
        """The nominal model's next state A0 s + B0 a for rows S (N, n), A (N, m), or one s, a."""
        A0, B0 = self.prior()
        return np.asarray(S, float) @ A0.T + np.asarray(A, float) @ B0.T


READ_ONLY = {'read_only': True}


@dataclass
class LearnerNodeConfig(LearnerConfig):
    """LearnerConfig plus what only the node needs (periods in the node's clock, paths)."""

    retrain_period: float = field(default=2.5, metadata=READ_ONLY)    # the timer's period
    dt_tolerance: float = field(default=0.2, metadata=READ_ONLY)      # the pairer's
    inline_cycle: bool = field(default=False, metadata=READ_ONLY)     # the worker thread or not
    model_path: str = ''
    save_period: float = 60.0
    load_path: str = field(default='', metadata=READ_ONLY)            # read once, at start-up
    warn_period: float = 5.0
    source_check_period: float = field(default=1.0, metadata=READ_ONLY)   # the watch's timer [wall s]; 0: off
    model_map: bool = True      # publish blimp/learner/model_map after each cycle (bench_model_map)
    model_map_size: int = 128   # its pixels per side of the (h, ḣ) box

    def validate(self) -> 'LearnerNodeConfig':
        """Raise ValueError naming the first bad parameter; return self."""
        if self.n_actions != N_ACTIONS:
            raise ValueError(f'parameter n_actions: the motor command carries {N_ACTIONS} action')
        for name in ('x_lo', 'x_hi'):
            if len(getattr(self, name)) != N_STATES + N_ACTIONS:
                raise ValueError(f'parameter {name}: must have {N_STATES + N_ACTIONS} values [h, hdot, a]')
        super().validate()
        run_checks([
            timer_period('retrain_period', self.retrain_period),
            ('dt_tolerance', lambda: self.dt_tolerance > 0, 'must be positive'),
            ('save_period', lambda: self.save_period > 0, 'must be positive'),
            ('warn_period', lambda: self.warn_period >= 0, 'must be non-negative'),
            timer_period('source_check_period', self.source_check_period, off=True),
            ('model_map_size', lambda: 16 <= self.model_map_size <= 1024, 'must be in [16, 1024] pixels')])
        return self
