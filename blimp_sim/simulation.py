"""The simulated blimp over time, without ROS: state, sim clock, held command, noise source.

``Simulation`` is what the sim node steps: it owns the model, the full internal state, the
integer-nanosecond sim time and the random generator, so every random draw happens in one
fixed order per step (process noise, lift drift, sensor noise) and a seed fixes a run.
It also counts the steps in which the blimp touched its floor or ceiling (``contacts``,
``last_step_touched``, ``last_contact_time``): a transition over such a step is not the free
dynamics. ``CommandHold`` is the zero-order hold of the motor command with its staleness rule.
"""
import math
from typing import Optional, Sequence

import numpy as np

from blimp_sim.heave import BlimpHeave
from blimp_sim.model import stop_at_walls


class NonFiniteState(ValueError):
    """A step whose result is not finite (physics that make RK4 diverge); the state is kept."""


class CommandHold:
    """Latest accepted command, held until replaced; the safe action when none is fresh.

    A command is stale when it is older than ``timeout`` sim seconds (0: never stale) or
    when none has been accepted yet. Accepted commands are saturated to [−1, 1].
    """

    def __init__(self, safe_action: Sequence[float], timeout: float):
        self.safe_action = np.asarray(safe_action, dtype=float)
        self.timeout = float(timeout)
        self.action_: Optional[np.ndarray] = None
        self.t_: Optional[float] = None
        self.accepted = 0
        self.rejected = 0

    def accept(self, a, t: float) -> None:
        """Hold command ``a`` received at sim time ``t``."""
        self.action_ = np.clip(np.asarray(a, dtype=float), -1.0, 1.0)
        self.t_ = float(t)
        self.accepted += 1

    def clear(self) -> None:
        """Forget the held command: the safe action applies until the next one is accepted."""
        self.action_, self.t_ = None, None

    def reject(self) -> None:
        """Count a command that broke the contract; the held one stays."""
        self.rejected += 1

    def stale(self, t: float) -> bool:
        """True when no command is fresh at sim time ``t``."""
        if self.action_ is None:
            return True
        return self.timeout > 0 and t - self.t_ > self.timeout + 1e-9

    def action(self, t: float) -> np.ndarray:
        """The action to apply from sim time ``t``: the held command, or the safe one if stale."""
        return self.safe_action.copy() if self.stale(t) else self.action_.copy()


class Simulation:
    """A BlimpHeave run: step k takes state s_k at t_k to s_{k+1} at t_k + dt.

    ``observed`` is the sensor reading of the current state (drawn once per state), the
    thing to publish. Noise comes from ``seed`` (None: OS entropy); zero noise parameters
    make the run deterministic whatever the seed.

    Wall contacts: ``last_step_touched`` says whether the last step met the floor or the
    ceiling (the transition from the previous state to ``state`` is then not the free
    dynamics), ``contacts`` counts such steps, ``last_contact_time`` [s] / ``last_contact_ns``
    is the sim time of the state that ended the last of them (None before any) and
    ``last_contact_wall`` names its wall ('floor' or 'ceiling'). The sensor noise is on
    ``observed`` only: ``state`` never leaves [h_min, h_max], ``observed`` may. An initial
    height beyond a wall starts on it (the sim node's ``initial_state`` is not refused for it).
    """

    def __init__(self, model: BlimpHeave, initial_state: Sequence[float], seed: Optional[int],
                 hold: CommandHold, start_ns: int = 0):
        self.model = model
        self.rng = np.random.default_rng(seed)
        self.hold = hold
        self.state = self._within_walls(model, model.full_state(np.asarray(initial_state, dtype=float),
                                                                hold.safe_action))
        self.t_ns = int(start_ns)
        self.k = 0
        self.stale_steps = 0
        self.contacts = 0
        self.last_step_touched = False
        self.last_contact_ns: Optional[int] = None
        self.last_contact_wall: Optional[str] = None
        self.last_action = hold.safe_action.copy()
        self.observed = model.observe(self.state, rng=self.rng)

    @property
    def t(self) -> float:
        """Sim time of the current state [s]."""
        return self.t_ns * 1e-9

    @property
    def last_contact_time(self) -> Optional[float]:
        """Sim time [s] of the state that ended the last step with a wall contact; None before any."""
        return None if self.last_contact_ns is None else self.last_contact_ns * 1e-9

    @property
    def dt_ns(self) -> int:
        """The period in integer nanoseconds (sim time advances exactly by it)."""
        return int(round(self.model.dt * 1e9))

    def step(self, action: Optional[Sequence[float]] = None) -> np.ndarray:
        """Advance one period with ``action`` (else the held command or the safe action).

        Returns the new observed state. A step whose state is not finite raises NonFiniteState
        and leaves the simulation at its last finite state (and its contact record as it was).
        """
        if action is None:
            if self.hold.stale(self.t):
                self.stale_steps += 1
            a = self.hold.action(self.t)
        else:
            a = np.clip(np.asarray(action, dtype=float).ravel(), -1.0, 1.0)
        with np.errstate(over='ignore', invalid='ignore'):   # divergence is reported below
            new, touched = self.model.step_with_contact(self.state, a, rng=self.rng)
        if not np.all(np.isfinite(new)):
            raise NonFiniteState(f'the state went non-finite in the step from t = {self.t:.3f} s '
                                 f'(state {np.round(self.state, 4).tolist()}, action {a.tolist()})')
        self.last_action = a
        self.state = new
        self.model.advance_drift(self.rng)
        self.t_ns += self.dt_ns
        self.k += 1
        self.last_step_touched = touched
        if touched:
            self.contacts += 1
            self.last_contact_ns = self.t_ns
            m = self.model
            ceiling = math.isinf(m.h_min) or (not math.isinf(m.h_max) and new[0] > 0.5 * (m.h_min + m.h_max))
            self.last_contact_wall = 'ceiling' if ceiling else 'floor'
        self.observed = self.model.observe(self.state, rng=self.rng)
        return self.observed

    def replace_model(self, model: BlimpHeave, keep_lift: bool = True) -> None:
        """Swap in new parameters mid-run; the state carries over (motor state added or dropped).

        New walls that exclude the current height put the blimp on the nearer one, its speed
        into it zeroed (not counted as a contact: no step was taken).
        """
        if keep_lift:
            model.L0 = self.model.L0
            model._params['L0'] = model.L0
        s = self.state[:2]
        self.state = model.full_state(s, self.last_action) if model.n_states != 2 else s.copy()
        self.state = self._within_walls(model, self.state)
        self.model = model

    @staticmethod
    def _within_walls(model: BlimpHeave, state: np.ndarray) -> np.ndarray:
        """``state`` with a height beyond a wall put on it, its speed into it zeroed."""
        return state if model.walls is None else stop_at_walls(state, model.walls)[0]
