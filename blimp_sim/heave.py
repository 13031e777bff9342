"""Vertical (heave) dynamics of a blimp (docs/sim_preset.md gives every value's source).

    (m + m_a) ḧ = L0 + T − c1 ḣ − c2 |ḣ| ḣ,    T = k_T·sat(a)   (a ≥ 0; reverse: ratio·k_T·sat(a))

With a motor lag ``tau_m > 0`` the thrust is a state, τ_m Ṫ = k_T·sat(a) − T, and the internal
state is [h, ḣ, T] (3 entries); the observable state stays s = [h, ḣ] (``observe``,
``n_observed``). Without lag (the paper preset) the state is s = [h, ḣ] itself. The net lift L0
drifts slowly (helium leak, temperature): ``advance_drift`` moves it by one period, and the sim
calls it once per step; ``step`` itself never changes L0, so it stays a pure map, and
``replaced(L0=...)`` gives the same blimp at another lift (the dynamics at another time).

The flight room's floor and ceiling, ``h_min`` and ``h_max``, stop the blimp: an inelastic
contact (ḣ set to 0, the motor's thrust state untouched) checked after every RK4 sub-step and
after the process noise, so the true height never leaves [h_min, h_max]; the blimp stays on a
wall while the net force pushes into it and leaves when it pulls away. ``step_with_contact``
reports a contact; ±inf (or None) is no wall.
"""
import math
from typing import Any, Dict, Optional

import numpy as np

from blimp_sim.model import DiscreteModel, ModelError, Walls

_NO_EFFECTS = {'seed': None, 'L0_rate': 0.0, 'L0_walk': 0.0, 'tau_m': 0.0, 'reverse_thrust_ratio': 1.0}

#: The paper's real blimp (1.8 m × 1.0 m spheroid): m_eff = 1.135 + 0.77 ≈ 1.9 kg, 4 samples/s,
#: the real-blimp box. Terminal speed at a = 1 is ≈ 0.73 m/s (the paper saw 0.7). The effects of
#: a real one, estimated in docs/sim_preset.md: a cambered propeller's weaker reverse thrust, the
#: motor's lag, helium permeating a polyurethane envelope, the air's temperature changing the lift
#: of a taut envelope. Floor and ceiling at ±1.1 m: the paper's blimp had 2.2 m of height.
REALISTIC: Dict[str, Any] = {
    'seed': None, 'm': 1.135, 'm_a': 0.77, 'L0': 0.02, 'k_T': 0.3, 'c1': 0.05, 'c2': 0.51,
    'reverse_thrust_ratio': 0.6, 'tau_m': 0.1, 'L0_rate': -3.8e-6, 'L0_walk': 3.2e-4,
    'h_min': -1.1, 'h_max': 1.1,
    'dt': 0.25, 'substeps': 10, 'process_noise_std': [0.002, 0.005], 'sensor_noise_std': [0.01, 0.02],
    'box_low': [-1.0, -0.6, -1.0], 'box_high': [1.0, 0.6, 1.0],
}

#: The paper's simulated blimp (section IV-A): F_m = 10 N·a on m = 1 kg, δt = 0.2 s (5 samples/s),
#: box h∈[−5,5] m, ḣ∈[−1,1] m/s. The paper gives no drag or noise figures; the drag is the
#: realistic preset's, the noise a small Gaussian as the paper describes. No walls.
PAPER: Dict[str, Any] = {
    **_NO_EFFECTS, 'm': 1.0, 'm_a': 0.0, 'L0': 0.0, 'k_T': 10.0, 'c1': 0.05, 'c2': 0.5,
    'h_min': -math.inf, 'h_max': math.inf,
    'dt': 0.2, 'substeps': 10, 'process_noise_std': [0.01, 0.01], 'sensor_noise_std': [0.0, 0.0],
    'box_low': [-5.0, -1.0, -1.0], 'box_high': [5.0, 1.0, 1.0],
}


class BlimpHeave(DiscreteModel):
    """Blimp heave model; state [h, ḣ] (and T with lag; SI, z up), action [a] ∈ [−1, 1] saturated.

    Parameters (``from_params`` keys; presets ``realistic`` (default) and ``paper``):
    m, m_a [kg], L0 [N], k_T [N], reverse_thrust_ratio (k_T⁻/k_T), c1 [N·s/m], c2 [kg/m],
    tau_m [s] (0: no lag, else ≥ dt/substeps/2), L0_rate [N/s], L0_walk [N/√s] (random walk,
    needs a random source), h_min, h_max [m] (floor and ceiling; −inf/inf or None: none; the
    box's h range must lie within them), dt [s], substeps, process_noise_std and
    sensor_noise_std [σ_h, σ_ḣ], box_low/box_high over [h, ḣ, a], seed (None: noise only from
    an explicit rng).
    """

    STATE_NAMES = ('h', 'hdot')
    ACTION_NAMES = ('a',)
    PRESETS = {'realistic': REALISTIC, 'paper': PAPER}

    @classmethod
    def realistic(cls, **overrides) -> 'BlimpHeave':
        """The real-blimp preset (dt 0.25 s, box h∈[−1,1], ḣ∈[−0.6,0.6]), with overrides."""
        return cls(**{**REALISTIC, **overrides})

    @classmethod
    def paper(cls, **overrides) -> 'BlimpHeave':
        """The paper's simulation preset (F_m = 10 N, m = 1 kg, dt 0.2 s, box h∈[−5,5]), with overrides."""
        return cls(**{**PAPER, **overrides})

    def _validate(self, p):
        p = super()._validate(p)
        self._positive(p, ['m', 'k_T'])
        self._positive(p, ['m_a', 'c1', 'c2', 'tau_m', 'L0_walk', 'reverse_thrust_ratio'], strict=False)
        for name in ('L0', 'L0_rate'):
            try:
                p[name] = float(p[name])
            except (TypeError, ValueError):
                raise ModelError(f"parameter '{name}': must be a number, got {p[name]!r}") from None
            if not math.isfinite(p[name]):
                raise ModelError(f"parameter '{name}': must be finite, got {p[name]!r}")
        # RK4 on τ_m Ṫ = −T is stable for sub-steps up to 2.78 τ_m; up to 2 τ_m keeps a margin.
        min_tau = 0.5 * p['dt'] / p['substeps']
        if 0 < p['tau_m'] < min_tau:
            raise ModelError(f"parameter 'tau_m': must be 0 (no lag) or >= dt/substeps/2 = {min_tau:g} s "
                             f"(raise substeps for a faster motor), got {p['tau_m']!r}")
        self._validate_walls(p)
        return p

    @staticmethod
    def _validate_walls(p):
        for name, none, wall in (('h_min', -math.inf, 'floor'), ('h_max', math.inf, 'ceiling')):
            value = p[name]
            try:
                p[name] = none if value is None else float(value)
            except (TypeError, ValueError):
                raise ModelError(f"parameter '{name}': must be a number, {none} or None (no {wall}), "
                                 f"got {value!r}") from None
            if math.isnan(p[name]) or p[name] == -none:
                raise ModelError(f"parameter '{name}': must be a finite number, {none} or None "
                                 f"(no {wall}), got {value!r}")
        if not p['h_min'] < p['h_max']:
            raise ModelError(f"parameter 'h_min': must be < h_max = {p['h_max']!r} (floor below ceiling), "
                             f"got {p['h_min']!r}")
        if p['box_low'][0] < p['h_min']:
            raise ModelError(f"parameter 'box_low': its h = {p['box_low'][0]!r} lies below the floor "
                             f"h_min = {p['h_min']!r} (the box's h range must lie within [h_min, h_max])")
        if p['box_high'][0] > p['h_max']:
            raise ModelError(f"parameter 'box_high': its h = {p['box_high'][0]!r} lies above the ceiling "
                             f"h_max = {p['h_max']!r} (the box's h range must lie within [h_min, h_max])")

    @property
    def walls(self) -> Optional[Walls]:
        """(0, 1, h_min, h_max): h (velocity ḣ) between floor and ceiling; None when both are infinite."""
        if math.isinf(self.h_min) and math.isinf(self.h_max):
            return None
        return 0, 1, self.h_min, self.h_max

    @property
    def m_eff(self) -> float:
        """Mass plus added mass [kg]."""
        return self.m + self.m_a

    @property
    def lag(self) -> bool:
        """True when the motor lag is on and the internal state is [h, ḣ, T]."""
        return self.tau_m > 0

    @property
    def n_states(self) -> int:
        """3 with motor lag ([h, ḣ, T]), else 2."""
        return 3 if self.lag else 2

    @property
    def state_names(self):
        """('h', 'hdot', 'T') with lag, else ('h', 'hdot')."""
        return (*self.STATE_NAMES, 'T') if self.lag else tuple(self.STATE_NAMES)

    @property
    def n_observed(self) -> int:
        """2: s = [h, ḣ]."""
        return 2

    def thrust(self, a) -> np.ndarray:
        """Steady motor thrust [N] of command a: k_T·sat(a), reverse scaled by the ratio."""
        a = np.clip(a, -1.0, 1.0)
        return self.k_T * np.where(a >= 0, a, self.reverse_thrust_ratio * a)

    def derivative(self, state, action) -> np.ndarray:
        """[ḣ, ḧ] (and Ṫ with lag) of the heave ODE."""
        if state.ndim == 1 and np.ndim(action) == 1:
            return self._derivative_one(state, action)
        v = state[..., 1]
        T_cmd = self.thrust(action[..., 0])
        T = state[..., 2] if self.lag else T_cmd
        acc = (self.L0 + T - self.c1 * v - self.c2 * np.abs(v) * v) / self.m_eff
        if self.lag:
            return np.stack([v, acc, (T_cmd - T) / self.tau_m], axis=-1)
        return np.stack([v, acc], axis=-1)

    def _derivative_one(self, state, action) -> np.ndarray:
        """``derivative`` of one state in Python floats.

        The same operations in the same order (the same numbers, test_dynamics), without numpy's
        per-call overhead on 3 entries, which made the sim's RK4 a quarter of a closed-loop
        flight (40 calls per step).
        """
        v = float(state[1])
        a = min(max(float(action[0]), -1.0), 1.0)
        T_cmd = self.k_T * (a if a >= 0 else self.reverse_thrust_ratio * a)
        T = float(state[2]) if self.lag else T_cmd
        acc = (self.L0 + T - self.c1 * v - self.c2 * abs(v) * v) / self.m_eff
        return np.array([v, acc, (T_cmd - T) / self.tau_m] if self.lag else [v, acc])

    def full_state(self, s, a=None) -> np.ndarray:
        """Internal state for s = [h, ḣ]: with lag, T set to its steady value for a (0 if None)."""
        s = np.asarray(s, dtype=float)
        if s.shape[-1] == self.n_states:
            return s
        if not self.lag or s.shape[-1] != 2:
            return self._as_state(s)
        T = np.zeros(s.shape[:-1]) if a is None else self.thrust(self._as_action(s, a)[..., 0])
        return np.concatenate([s, np.broadcast_to(T, s.shape[:-1])[..., None]], axis=-1)

    def trim_action(self) -> float:
        """The action whose thrust cancels the net lift L0 (hover), saturated to [−1, 1]."""
        k = self.k_T if self.L0 <= 0 else self.k_T * self.reverse_thrust_ratio
        return float(np.clip(-self.L0 / k, -1.0, 1.0)) if k > 0 else 0.0

    def advance_drift(self, rng: Optional[np.random.Generator] = None) -> float:
        """Move L0 by one period: L0_rate·dt plus, with a random source, L0_walk·√dt·N(0, 1)."""
        src = rng if rng is not None else self.rng
        self.L0 += self.L0_rate * self.dt
        if src is not None and self.L0_walk > 0:
            self.L0 += self.L0_walk * math.sqrt(self.dt) * float(src.standard_normal())
        self._params['L0'] = self.L0
        return self.L0
