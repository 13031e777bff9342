"""The sim node's settings, without rclpy: the parameters of blimp_sim_node and their validation.

One field is one parameter. The physics fields default to None, which is the ``preset``'s value:
``validate`` fills them in from the preset (so a config built from a params file holds the
values the sim runs with) and ``model`` builds the BlimpHeave. The box is the learner's
business, not the sim's, and the model's own ``seed`` is the node's.
"""
import math
from dataclasses import dataclass, field, fields, replace
from typing import Dict, List, Optional

from blimp_learning.params.rules import run_checks, timer_period
from blimp_sim.heave import BlimpHeave
from blimp_sim.model import ModelError

READ_ONLY = {'read_only': True}
#: RK4 sub-steps per period at most: 1000 already cost ~100x the default 10 per state.
MAX_SUBSTEPS = 1000
#: A stamp's seconds are an int32: the sim's time must stay below.
MAX_TIME = 2.0 ** 31 - 1
#: Preset keys that are not the node's physics parameters.
NOT_PHYSICS = ('seed', 'box_low', 'box_high')


@dataclass
class SimConfig:
    """Parameters of the sim node (SI units); physics None = the preset's value."""

    preset: str = field(default='realistic', metadata=READ_ONLY)   # the physics defaults
    # heave model (blimp_sim.heave; every value's source: docs/sim_preset.md)
    m: Optional[float] = None
    m_a: Optional[float] = None
    L0: Optional[float] = None
    k_T: Optional[float] = None
    reverse_thrust_ratio: Optional[float] = None
    c1: Optional[float] = None
    c2: Optional[float] = None
    tau_m: Optional[float] = None
    L0_rate: Optional[float] = None
    L0_walk: Optional[float] = None
    dt: Optional[float] = None                 # the period: one state per step
    substeps: Optional[int] = None
    process_noise_std: Optional[tuple] = None
    sensor_noise_std: Optional[tuple] = None
    h_min: Optional[float] = None              # the floor [m] (-.inf: none)
    h_max: Optional[float] = None              # the ceiling [m] (.inf: none)
    # node
    initial_state: tuple = field(default=(0.0, 0.0), metadata=READ_ONLY)   # [h, ḣ]; motor at the safe action
    seed: int = field(default=0, metadata=READ_ONLY)           # -1: fresh OS entropy each run
    publish_clock: bool = field(default=False, metadata=READ_ONLY)
    start_time: float = field(default=0.0, metadata=READ_ONLY)   # sim time of the first state [s]
    real_time_factor: float = 1.0      # sim s per wall s; 0 or inf: as fast as possible
    lockstep: bool = False
    lockstep_timeout: float = 2.0      # wall s to wait for the command of a step; 0: forever
    command_timeout: float = 1.0       # sim s after which the held command is stale; 0: never
    safe_action: tuple = (0.0,)        # applied with no command or a stale one
    wait_for_subscribers: int = 0      # hold the first state until this many state subscribers match
    warn_period: float = 5.0           # wall s between repeated warnings of one kind
    source_check_period: float = field(default=1.0, metadata=READ_ONLY)   # wall s; 0: off

    @staticmethod
    def physics_names() -> tuple:
        """The BlimpHeave parameters the node exposes, in the order of the fields."""
        return tuple(f.name for f in fields(SimConfig) if f.default is None)

    def physics(self) -> Dict:
        """The physics parameters that are set (None ones are the preset's)."""
        return {k: getattr(self, k) for k in self.physics_names() if getattr(self, k) is not None}

    def model(self) -> BlimpHeave:
        """The BlimpHeave of the preset and the physics set here; ModelError naming a bad value.

        It has no seed of its own: the node's random source drives it.
        """
        return BlimpHeave.from_params({'preset': self.preset, **self.physics()})

    def step_period(self) -> float:
        """Wall seconds per step at ``real_time_factor``; 0 for as fast as possible."""
        rtf = self.real_time_factor
        return 0.0 if rtf == 0 or math.isinf(rtf) else self.dt / rtf

    def validate(self) -> 'SimConfig':
        """The config with the preset's physics filled in; ValueError naming the first bad parameter."""
        if not isinstance(self.preset, str) or self.preset not in BlimpHeave.PRESETS:
            raise ValueError(f'parameter preset: must be one of {sorted(BlimpHeave.PRESETS)}, '
                             f'got {self.preset!r}')
        if self.substeps is not None and self.substeps > MAX_SUBSTEPS:
            raise ValueError(f'parameter substeps: at most {MAX_SUBSTEPS}, got {self.substeps}')
        if self.dt is not None:   # the period of the states (the step timer's at real time), first
            run_checks([timer_period('dt', self.dt)])
        try:
            model = self.model()
        except ModelError as exc:
            raise ValueError(str(exc)) from None
        resolved = replace(self, **{k: (tuple(v) if isinstance(v, list) else v)
                                    for k, v in model.params.items() if k in self.physics_names()})
        resolved._check_node()
        return resolved

    def _check_node(self) -> None:
        def finite_non_negative(name):
            return name, lambda: 0 <= getattr(self, name) < math.inf, 'must be finite and >= 0'

        checks = [
            ('initial_state', lambda: len(self.initial_state) == 2
             and all(map(math.isfinite, self.initial_state)), 'must be 2 finite numbers [h, ḣ]'),
            ('seed', lambda: self.seed >= -1, 'must be -1 (fresh entropy) or >= 0'),
            finite_non_negative('start_time'),
            ('start_time', lambda: self.start_time < MAX_TIME,
             f'must be below {MAX_TIME:.0f} s (a stamp\'s seconds)'),
            ('real_time_factor', lambda: self.real_time_factor >= 0,
             'must be >= 0 (0 or .inf: as fast as possible)'),
            ('real_time_factor', lambda: self.step_period() == 0 or timer_period('', self.step_period())[1](),
             f'dt / real_time_factor is the step timer\'s period: must be at most a day, got '
             f'{self.step_period():g} s'),
            *map(finite_non_negative, ('lockstep_timeout', 'command_timeout')),
            ('warn_period', lambda: self.warn_period >= 0, 'must be >= 0 (.inf: each kind once)'),
            timer_period('source_check_period', self.source_check_period, off=True),
            ('safe_action', lambda: len(self.safe_action) == 1 and abs(self.safe_action[0]) <= 1,
             'must be one value in [-1, 1]'),
            ('wait_for_subscribers', lambda: self.wait_for_subscribers >= 0, 'must be >= 0'),
        ]
        run_checks(checks)

    def warnings(self) -> List[str]:
        """Settings that run but are likely not meant."""
        out = []
        if self.tau_m >= self.dt:
            out.append(f'parameter tau_m: the motor lags {self.tau_m:g} s, {self.tau_m / self.dt:.1f} '
                       f'state periods (dt {self.dt:g} s): the thrust is a state the learner does not '
                       'observe (its previous_action: true gives it the previous command)')
        return out
