"""What BlimpHeave and CartPole share: validated parameters, RK4 stepping, noise, a box.

A model is a discrete map s' = F(s, a) over one period ``dt``: the ODE ``derivative`` held at
the action a (zero-order hold) and integrated by RK4 in ``substeps`` sub-steps, plus Gaussian
process noise. Noise is drawn only from a random source: the ``rng`` argument of ``step``, else
the model's own generator when its ``seed`` parameter is set; with neither, or with
``noise_free=True``, the step is the exact noise-free map (test-set ground truth).

A model may hold one state entry between walls (``walls``: the blimp's floor and ceiling).
The walls act after every RK4 sub-step and after the process noise: a state past a wall is put
back on it and a velocity into it is zeroed (an inelastic contact, exact to the sub-step), so
the state never passes a wall. ``step_with_contact`` also says whether that happened.
"""
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from blimp_sim.box import Box
from blimp_sim.integrators import rk4


class ModelError(ValueError):
    """A model parameter is missing, unknown or out of range; the message names it."""


def _check(name: str, ok: bool, need: str, value) -> None:
    if not ok:
        raise ModelError(f"parameter '{name}': must be {need}, got {value!r}")


#: (position index, velocity index, low wall, high wall) of a state entry held between walls.
Walls = Tuple[int, int, float, float]


def stop_at_walls(x: np.ndarray, walls: Walls) -> Tuple[np.ndarray, np.ndarray]:
    """Inelastic walls: (x with the position clamped and a velocity into a wall zeroed, touched).

    ``touched`` (x.shape[:-1]) is True where the position was past a wall, or on one with its
    velocity into it. A state on a wall moving away (or at rest) is left alone.
    """
    pos, vel, lo, hi = walls
    p, v = x[..., pos], x[..., vel]
    into = ((p <= lo) & (v < 0)) | ((p >= hi) & (v > 0))
    touched = into | (p < lo) | (p > hi)
    if np.any(touched):
        x = x.copy()
        x[..., pos] = np.clip(p, lo, hi)
        x[..., vel] = np.where(into, 0.0, v)
    return x, touched


class DiscreteModel:
    """Base class: subclasses define PRESETS, STATE_NAMES, ACTION_NAMES and ``derivative``."""

    STATE_NAMES: Sequence[str] = ()
    ACTION_NAMES: Sequence[str] = ()
    #: name -> full parameter dict; the first is the default preset of ``from_params``.
    PRESETS: Mapping[str, Mapping[str, Any]] = {}

    def __init__(self, **params):
        defaults = next(iter(self.PRESETS.values()))
        unknown = sorted(set(params) - set(defaults))
        if unknown:
            raise ModelError(f"parameter '{unknown[0]}': unknown for {type(self).__name__} "
                             f"(known: {', '.join(sorted(defaults))})")
        p = {**defaults, **params}
        self._params = self._validate(p)
        for k, v in self._params.items():
            setattr(self, k, v)
        self.rng = None if self.seed is None else np.random.default_rng(self.seed)

    # --- construction ---------------------------------------------------------------------

    @classmethod
    def from_params(cls, d: Optional[Mapping[str, Any]] = None):
        """Model from a parameter dict (YAML): optional ``preset`` name, then overrides."""
        d = dict(d or {})
        preset = d.pop('preset', next(iter(cls.PRESETS)))
        if preset not in cls.PRESETS:
            raise ModelError(f"parameter 'preset': must be one of {sorted(cls.PRESETS)}, got {preset!r}")
        return cls(**{**cls.PRESETS[preset], **d})

    def replaced(self, **changes) -> 'DiscreteModel':
        """A new model with ``changes`` to the parameters, validated like the constructor's."""
        return type(self)(**{**self.params, **changes})

    @property
    def params(self) -> Dict[str, Any]:
        """The full validated parameter dict; ``type(m)(**m.params)`` rebuilds the model."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self._params.items()}

    def _validate(self, p: Dict[str, Any]) -> Dict[str, Any]:
        """Check and normalise the common parameters; subclasses extend it."""
        n_obs = len(self.STATE_NAMES)
        d = len(self.STATE_NAMES) + len(self.ACTION_NAMES)
        try:
            p['dt'] = float(p['dt'])
            p['substeps'] = int(p['substeps'])
        except (TypeError, ValueError) as err:
            raise ModelError(f"parameter 'dt'/'substeps': not a number ({err})") from None
        _check('dt', np.isfinite(p['dt']) and p['dt'] > 0, 'a finite number > 0', p['dt'])
        _check('substeps', p['substeps'] >= 1, 'an integer >= 1', p['substeps'])
        for name, size in (('process_noise_std', n_obs), ('sensor_noise_std', n_obs),
                           ('box_low', d), ('box_high', d)):
            arr = np.asarray(p[name], dtype=float).ravel()
            _check(name, arr.size == size and np.all(np.isfinite(arr)), f'{size} finite numbers', p[name])
            if name.endswith('noise_std'):
                _check(name, np.all(arr >= 0), 'non-negative', p[name])
            p[name] = tuple(float(v) for v in arr)
        _check('box_high', np.all(np.asarray(p['box_high']) >= p['box_low']), '>= box_low', p['box_high'])
        if p['seed'] is not None:
            _check('seed', int(p['seed']) >= 0, 'None or an integer >= 0', p['seed'])
            p['seed'] = int(p['seed'])
        return p

    def _positive(self, p: Dict[str, Any], names: Sequence[str], strict: bool = True) -> None:
        for name in names:
            try:
                p[name] = float(p[name])
            except (TypeError, ValueError):
                raise ModelError(f"parameter '{name}': must be a number, got {p[name]!r}") from None
            ok = np.isfinite(p[name]) and (p[name] > 0 if strict else p[name] >= 0)
            _check(name, ok, 'finite and ' + ('> 0' if strict else '>= 0'), p[name])

    # --- dimensions -------------------------------------------------------------------------

    @property
    def n_states(self) -> int:
        """Length of the full internal state vector that ``step`` takes and returns."""
        return len(self.STATE_NAMES)

    @property
    def state_names(self) -> Sequence[str]:
        """Names of the full internal state's entries."""
        return tuple(self.STATE_NAMES)

    @property
    def n_observed(self) -> int:
        """Length of the observable state s (what a learner sees)."""
        return len(self.STATE_NAMES)

    @property
    def n_actions(self) -> int:
        """Length of the action vector a."""
        return len(self.ACTION_NAMES)

    @property
    def box(self) -> Box:
        """The experiment's state-action box over x = [s, a] (observable states only)."""
        return Box(self.box_low, self.box_high, list(self.STATE_NAMES) + list(self.ACTION_NAMES),
                   self.n_observed)

    # --- dynamics ---------------------------------------------------------------------------

    def derivative(self, state, action) -> np.ndarray:
        """ds/dt at (state (..., n_states), action (..., n_actions)); the ODE right-hand side."""
        raise NotImplementedError

    def _as_action(self, state: np.ndarray, action) -> np.ndarray:
        a = np.asarray(action, dtype=float)
        if self.n_actions == 1 and (a.ndim == 0 or a.ndim == state.ndim - 1):
            a = a[..., None]   # one action: a scalar, or one per state row
        if a.shape[-1:] != (self.n_actions,):
            raise ValueError(f'action: expected (..., {self.n_actions}), got shape {a.shape}')
        return a

    def _as_state(self, state) -> np.ndarray:
        s = np.asarray(state, dtype=float)
        if s.shape[-1:] != (self.n_states,):
            raise ValueError(f'state: expected (..., {self.n_states}) {list(self.state_names)}, '
                             f'got shape {s.shape}')
        return s

    def _noise_source(self, rng, noise_free: bool):
        if noise_free:
            return None
        return rng if rng is not None else self.rng

    @property
    def walls(self) -> Optional[Walls]:
        """(position index, velocity index, low, high) of a state entry held between walls; None: none."""
        return None

    def step(self, state, action, rng: Optional[np.random.Generator] = None,
             noise_free: bool = False) -> np.ndarray:
        """Next state after ``dt`` with the action held: RK4 plus process noise, within the walls.

        state (..., n_states), action (..., n_actions) (or (...) for one action); batches
        broadcast. Noise is drawn from ``rng``, else from the model's seeded generator; none
        with neither or with ``noise_free``. ``step_with_contact`` also reports wall contacts.
        """
        return self.step_with_contact(state, action, rng=rng, noise_free=noise_free)[0]

    def step_with_contact(self, state, action, rng: Optional[np.random.Generator] = None,
                          noise_free: bool = False):
        """(next state, touched): ``step``'s result and whether it met a wall in the period.

        ``touched`` is a bool for one state, a boolean array (state.shape[:-1]) for a batch;
        always False for a model without walls. It is True when, at the end of any RK4
        sub-step or after the process noise, the state was past a wall or on one moving into
        it (and was stopped there). Same draws from the random source as without walls.
        """
        s = self._as_state(state)
        a = self._as_action(s, action)
        walls = self.walls
        touched = np.zeros(s.shape[:-1], dtype=bool)
        if walls is None:
            nxt = rk4(self.derivative, s, a, self.dt, self.substeps)
        else:   # the same sub-steps as rk4(..., dt, substeps), the walls applied after each
            nxt, h = s, self.dt / self.substeps
            for _ in range(self.substeps):
                nxt, hit = stop_at_walls(rk4(self.derivative, nxt, a, h), walls)
                touched |= hit
        src = self._noise_source(rng, noise_free)
        sigma = np.asarray(self.process_noise_std)
        if src is not None and np.any(sigma > 0):
            noise = src.standard_normal(nxt.shape[:-1] + (self.n_observed,)) * sigma
            nxt = nxt.copy()
            nxt[..., :self.n_observed] += noise
            if walls is not None:
                nxt, hit = stop_at_walls(nxt, walls)
                touched |= hit
        return nxt, (bool(touched) if touched.ndim == 0 else touched)

    def observe(self, state, rng: Optional[np.random.Generator] = None,
                noise_free: bool = False) -> np.ndarray:
        """What a sensor reports of ``state``: the observable entries plus sensor noise."""
        s = self._as_state(state)[..., :self.n_observed]
        src = self._noise_source(rng, noise_free)
        sigma = np.asarray(self.sensor_noise_std)
        if src is not None and np.any(sigma > 0):
            s = s + src.standard_normal(s.shape) * sigma
        return np.array(s, dtype=float)

    def transitions(self, X, rng: Optional[np.random.Generator] = None,
                    noise_free: bool = False) -> np.ndarray:
        """Next observable states (N, n_observed) of state-action rows X (N, D) from ``box``.

        For models with hidden state (motor lag) the hidden entries start at their steady
        value for the row's action (see ``full_state``).
        """
        return self.transitions_with_contact(X, rng=rng, noise_free=noise_free)[0]

    def transitions_with_contact(self, X, rng: Optional[np.random.Generator] = None,
                                 noise_free: bool = False):
        """(``transitions(X)``, touched (N,)): which rows' steps met a wall (see ``step_with_contact``).

        A row that touched is not the free dynamics; a test set of the free dynamics drops it.
        """
        S, A = self.box.split(X)
        nxt, touched = self.step_with_contact(self.full_state(S, A), A, rng=rng, noise_free=noise_free)
        return nxt[..., :self.n_observed], touched

    def full_state(self, s, a=None) -> np.ndarray:
        """The internal state for observable s (no hidden state here: s itself)."""
        return self._as_state(s)

    def __repr__(self) -> str:
        return f'{type(self).__name__}(dt={self.dt}, substeps={self.substeps})'
