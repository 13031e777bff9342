"""Cart-pole with friction (Florian 2007) for the paper's second experiment (section IV-B).

R. V. Florian, "Correct equations for the dynamics of the cart-pole system" (2007).

State [x, ẋ, θ, θ̇] in SI (m, m/s, rad, rad/s), θ from upright, positive towards +x; action
[F] in N, positive towards +x. The paper's box in these units: x∈[−0.05, 0.05] m (±5 cm),
ẋ∈[−0.01, 0.01] m/s (±1 cm/s), θ∈[−π, π], θ̇∈[−1, 1] rad/s, F∈[−1, 1] N, 10 samples/s.
θ is not wrapped, so trajectories stay continuous.

Equations (M = m_c + m_p, s = sgn(N_c ẋ)); they follow from Newton-Euler for a uniform pole of
half-length l (inertia m_p l²/3 about its centre) on a cart with Coulomb friction μ_c·|N_c| on
the track and viscous friction μ_p θ̇ at the pivot:

    θ̈ = [g sinθ + cosθ((−F − m_p l θ̇²(sinθ + μ_c s cosθ))/M + μ_c g s) − μ_p θ̇/(m_p l)]
         / (l [4/3 − (m_p cosθ/M)(cosθ − μ_c s sinθ)])
    N_c = M g − m_p l (θ̈ sinθ + θ̇² cosθ)      (if sgn N_c flips, recompute θ̈ with the new s)
    ẍ = [F + m_p l (θ̇² sinθ − θ̈ cosθ) − μ_c N_c s] / M

Florian's paper itself was not retrievable here; the project notes had the denominator as
(cosθ − μ_c s), without sinθ. The Newton-Euler derivation gives μ_c s sinθ (the friction on
the normal force's θ̈ term), and test_dynamics checks these equations against a direct solve of
the Newton-Euler system. With μ_c = μ_p = 0 they are Barto, Sutton & Anderson's (and gym's).
"""
from typing import Any, Dict

import numpy as np

from blimp_sim.model import DiscreteModel

#: Barto, Sutton & Anderson 1983 physical constants; the paper's box and 10 samples/s.
PAPER: Dict[str, Any] = {
    'g': 9.8, 'm_c': 1.0, 'm_p': 0.1, 'l': 0.5, 'mu_c': 0.0005, 'mu_p': 0.000002, 'force_max': 10.0,
    'dt': 0.1, 'substeps': 10, 'process_noise_std': [1e-4, 1e-4, 1e-3, 1e-3],
    'sensor_noise_std': [0.0, 0.0, 0.0, 0.0], 'seed': None,
    'box_low': [-0.05, -0.01, -np.pi, -1.0, -1.0], 'box_high': [0.05, 0.01, np.pi, 1.0, 1.0],
}


class CartPole(DiscreteModel):
    """Cart-pole, state [x, ẋ, θ, θ̇] (SI), action [F] in N clipped to ±force_max.

    Parameters: g, m_c, m_p, l (half pole length), mu_c (cart-track Coulomb), mu_p (pivot
    viscous, N·m·s), force_max, dt, substeps, process_noise_std, sensor_noise_std (4 each),
    box_low/box_high over [x, ẋ, θ, θ̇, F], seed. Preset ``paper`` (the only one).
    """

    STATE_NAMES = ('x', 'xdot', 'theta', 'thetadot')
    ACTION_NAMES = ('F',)
    PRESETS = {'paper': PAPER}

    @classmethod
    def paper(cls, **overrides) -> 'CartPole':
        """The paper's cart-pole: classic constants, dt 0.1 s, box of section IV-B in SI."""
        return cls(**{**PAPER, **overrides})

    def _validate(self, p):
        p = super()._validate(p)
        self._positive(p, ['g', 'm_c', 'm_p', 'l', 'force_max'])
        self._positive(p, ['mu_c', 'mu_p'], strict=False)
        return p

    def _theta_acc(self, F, sin, cos, w, sgn):
        M = self.m_c + self.m_p
        mpl = self.m_p * self.l
        num = (self.g * sin
               + cos * ((-F - mpl * w * w * (sin + self.mu_c * sgn * cos)) / M + self.mu_c * self.g * sgn)
               - self.mu_p * w / mpl)
        den = self.l * (4.0 / 3.0 - self.m_p * cos / M * (cos - self.mu_c * sgn * sin))
        return num / den

    def derivative(self, state, action) -> np.ndarray:
        """[ẋ, ẍ, θ̇, θ̈] of the friction cart-pole equations (module docstring)."""
        xd, th, w = state[..., 1], state[..., 2], state[..., 3]
        F = np.clip(action[..., 0], -self.force_max, self.force_max)
        sin, cos = np.sin(th), np.cos(th)
        M = self.m_c + self.m_p
        mpl = self.m_p * self.l
        # Florian: assume N_c > 0 first, then redo the rows where the normal force came out negative.
        sgn = np.sign(xd)
        th_acc = self._theta_acc(F, sin, cos, w, sgn)
        Nc = M * self.g - mpl * (th_acc * sin + w * w * cos)
        flip = Nc < 0
        if np.any(flip):
            sgn = np.sign(Nc * xd)
            th_acc = np.where(flip, self._theta_acc(F, sin, cos, w, sgn), th_acc)
            Nc = M * self.g - mpl * (th_acc * sin + w * w * cos)
        x_acc = (F + mpl * (w * w * sin - th_acc * cos) - self.mu_c * Nc * sgn) / M
        return np.stack([xd, x_acc, w, th_acc], axis=-1)
