"""The online loop without ROS: simulator, pairing, learner and LQR tracker in one process.

The same core objects the nodes wrap, stepped in the order the lockstep ROS graph runs them:
state → (pairing, learner, controller) → command → next state, with the learner's cycle every
``retrain_period`` of sim time. Used for fast online experiments (Fig. 4), tests of the
learner's cycle and the soak; ``blimp demo`` runs the real nodes instead.
"""
from dataclasses import dataclass, field, replace
from typing import Callable, List, Optional, Tuple

import numpy as np

from blimp_learning.control.config import ControllerConfig
from blimp_learning.control.lqr import LQRTracker
from blimp_learning.control.mpc_params import SIM_TIME_LIMIT
from blimp_learning.control.supervisor import Supervisor
from blimp_learning.evaluation.flight import FlightSummary, loop_flight
from blimp_learning.evaluation.metrics import rms_error
from blimp_learning.online.config import LearnerConfig
from blimp_learning.online.learner import OnlineLearner
from blimp_learning.online.reports import CycleReport, Publication
from blimp_learning.online.transitions import TransitionPairer
from blimp_learning.online.viable import viable

#: Flight times [s] at which learning is reported (experiments, blimp eval, the demo's summary).
FLIGHT_CHECKPOINTS = (60.0, 120.0, 300.0, 600.0, 800.0)
FLIGHT_TEST_SIZE, FLIGHT_TEST_SEED = 500, 12345   # the held-out set a flight is scored on (demo, eval)


def flight_checkpoints(duration: float) -> list:
    """FLIGHT_CHECKPOINTS up to ``duration``, then every 600 s; ``duration`` itself last."""
    times = [t for t in FLIGHT_CHECKPOINTS if t < duration]
    t = FLIGHT_CHECKPOINTS[-1] + 600.0
    while t < duration:
        times.append(t)
        t += 600.0
    return times + [duration]


def held_out_set(sim_model, n: int, seed: int, L0: Optional[float] = None):
    """Held-out test set: n uniform state-actions X of the sim's box and their noise-free s'.

    Returns X (n, D) and S1 (n, n_observed); the same for the same seed and model. With motor lag
    the hidden thrust of a row [h, ḣ, a] is the steady thrust of its own a (the motor has settled
    on the command): s' is then a function of x alone, what a model of x = [s, a] can match
    exactly, and the tracker's f* holds a* at a target. The dynamics are the model's as it is at
    the call: a drifting sim's current L0. ``L0`` scores against another lift instead (e.g. the
    lift at the time a model is scored).
    """
    return _free_steps(sim_model, n, seed, L0)


def visitable_set(sim_model, n: int, seed: int, L0: Optional[float] = None):
    """``held_out_set`` restricted to the states the blimp may visit: X (n, 3), S1 (n, 2).

    The same uniform draw of the box, keeping only the rows that are viable by the sim's own
    noise-free dynamics (``online.viable.viable`` with ``true_predict``: the blimp can run up to
    them and stop inside the box's h range after them, docs/architecture.md §6), drawn again
    until n rows. A [h, ḣ, a] model only (the blimp's heave).
    """
    return _free_steps(sim_model, n, seed, L0, visitable=True)


def true_predict(sim_model) -> Callable:
    """``predict(S (n, 2), A (n, 1)) -> (mean, zeros)``: the sim's noise-free s', for ``viable``."""
    def predict(S, A):
        S1 = sim_model.transitions(np.column_stack([S, A]), noise_free=True)
        return S1, np.zeros_like(S1)
    return predict


def _free_steps(sim_model, n: int, seed: int, L0: Optional[float], visitable: bool = False):
    """(X, S1) of ``n`` rows of the box whose noise-free step meets no wall (``visitable``: and viable)."""
    rng = np.random.default_rng(seed)
    model = sim_model if L0 is None else sim_model.replaced(L0=L0)
    X, S1 = np.empty((0, sim_model.box.low.size)), np.empty((0, model.n_observed))
    while len(X) < n:   # rows whose step meets a wall are not the free dynamics: drawn again
        Xi = sim_model.box.sample(n - len(X), rng)
        S1i, touched = model.transitions_with_contact(Xi, noise_free=True)
        keep = ~touched
        if visitable:
            keep &= viable(true_predict(model), Xi, model.box.low[0], model.box.high[0], model.dt)
        X, S1 = np.vstack([X, Xi[keep]]), np.vstack([S1, S1i[keep]])
    return X, S1


def rmse(model, X: np.ndarray, S1: np.ndarray) -> np.ndarray:
    """Per-output RMSE of a DynamicsModel's predicted s' on a test set: (n_state,)."""
    ns = S1.shape[1]
    return rms_error(model.predict(X[:, :ns], X[:, ns:])[0], S1)


def nominal_rmse(config: LearnerConfig, X: np.ndarray, S1: np.ndarray) -> np.ndarray:
    """Per-output RMSE of the configuration's nominal linear model on a test set: (n_state,)."""
    ns = S1.shape[1]
    return rms_error(config.nominal(X[:, :ns], X[:, ns:]), S1)


@dataclass
class LoopRecord:
    """Per-cycle history of a closed-loop run."""

    t: List[float] = field(default_factory=list)
    active: List[int] = field(default_factory=list)
    rmse: List[np.ndarray] = field(default_factory=list)
    best_gain: List[float] = field(default_factory=list)
    fit_seconds: List[float] = field(default_factory=list)
    commands: List[float] = field(default_factory=list)
    h: List[float] = field(default_factory=list)               # the observed height at each step
    hdot: List[float] = field(default_factory=list)            # and speed
    reports: List[CycleReport] = field(default_factory=list)
    publications: List[Tuple[float, Publication]] = field(default_factory=list)   # (t, what was sent)


class ClosedLoop:
    """Sim + learner + supervised LQR tracker, stepped once per sim period.

    The learner's publications go through the controller's ``Supervisor`` stamped with the
    cycle's time, as the nodes' messages are: with no new publication the last law stays in use
    until it is ``model_timeout`` old. ``controller``: the controller node's settings (tracker,
    run-up, box, safe command, model timeout; ``bag.settings.controller_settings`` reads them
    from a params file), the node's defaults if None; its ``dt`` must be the learner's, as the
    node refuses Jacobians of another period. ``dt_tolerance`` defaults to the learner node's.
    """

    def __init__(self, simulation, config: LearnerConfig, controller: Optional[ControllerConfig] = None,
                 retrain_period: float = 2.5, test=None, dt_tolerance: float = 0.2):
        controller = (ControllerConfig() if controller is None else controller).validate()
        controller = replace(controller, mpc=replace(controller.mpc, time_limit=SIM_TIME_LIMIT))
        if not controller.matches_dt(config.dt):
            raise ValueError(f'parameter dt: the controller\'s {controller.dt:g} s is not the learner\'s '
                             f'{config.dt:g} s (the controller would refuse every model)')
        self.sim = simulation
        self.controller = controller
        self.learner = OnlineLearner(config, retrain_period=retrain_period)
        self.pairer = TransitionPairer(config.dt, dt_tolerance, config.x_lo, config.x_hi, config.n_actions)
        self.supervisor = Supervisor(*controller.supervisor_settings())
        self.retrain_period = retrain_period
        self.test = test
        self.next_cycle = retrain_period
        self.record = LoopRecord()

    @property
    def tracker(self) -> LQRTracker:
        """The supervised tracker."""
        return self.supervisor.tracker

    def _send(self, t: float, pub: Publication) -> None:
        """Hand a publication to the supervisor stamped ``t``, as the learner node's two messages."""
        self.record.publications.append((t, pub))
        self.supervisor.on_target(t, pub.model_seq, pub.s_star, pub.a_star)
        self.supervisor.on_jacobians(t, pub.model_seq, pub.A, pub.B, pub.f, pub.f_ends, pub.braking)

    def set_goal(self, z: float) -> str:
        """The operator's goal height z [m] from now (NaN cancels), as on the goal topic; its warning."""
        pub, warning = self.learner.set_goal(z, self.sim.t)
        if pub is not None:
            self._send(self.sim.t, pub)
        return warning

    def _cycle(self, t: float) -> None:
        pub, report = self.learner.cycle(t)
        if pub is not None:
            self._send(t, pub)
        r = self.record
        r.t.append(t)
        r.active.append(report.active_set_size)
        r.best_gain.append(report.best_gain)
        r.fit_seconds.append(report.fit_seconds)
        r.reports.append(report)
        if self.test is not None and self.learner.fitted:
            r.rmse.append(rmse(self.learner.model, *self.test))
        else:
            r.rmse.append(np.full(self.learner.n_states, np.nan))

    def step(self) -> None:
        """One sim period: observe, maybe run the learner's cycle, command, advance the sim."""
        t, s = self.sim.t, self.sim.observed[:self.learner.n_states]
        tr = self.pairer.on_state(t, s)
        if tr is not None:
            self.learner.observe(tr)
        if t + 1e-9 >= self.next_cycle:
            self._cycle(t)
            self.next_cycle += self.retrain_period
        a = self.supervisor.command(t, s)
        self.pairer.on_command(a)
        self.record.commands.append(float(a[0]))
        self.record.h.append(float(s[0]))
        self.record.hdot.append(float(s[1]))
        self.sim.step(a)
        if self.sim.last_step_touched:
            self.pairer.on_contact(self.sim.t)

    def summary(self) -> FlightSummary:
        """How the flight so far went (``flight.loop_flight``): box, walls, targets, motor, solves."""
        r = self.record
        return loop_flight(r.h, r.commands, getattr(self.sim, 'contacts', 0), self.learner, self.controller,
                           self.tracker)

    def run(self, duration: float) -> LoopRecord:
        """Step for ``duration`` sim seconds; return the record."""
        end = self.sim.t + duration
        while self.sim.t < end - 1e-9:
            self.step()
        return self.record
