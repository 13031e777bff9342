"""Flight-aware targets: the information a target brings per second of flight to it.

Online, every transition flown on the way to a target informs the model, and flight time is
what a run costs. ``flight_time`` estimates, for a (height, vertical speed) state, how long the
blimp needs from its current state to each candidate [h*, ḣ*, a*] with a bang-bang profile at
the nominal acceleration: stop, travel to the run-up point h* − sign(ḣ*)·ḣ*²/(2 acc) at up to
``v_max``, then accelerate to ḣ*. The rule 'flight' scores Σ_i Δ_i(x*) / (T(x*) + T0): T0 (one
retrain period) keeps a target next to the blimp from winning by being free to reach.
"""
import numpy as np

from .gain import information_gain


def flight_time(s_now, candidates, acc: float, v_max: float) -> np.ndarray:
    """Seconds (n,) from state s_now = [h, ḣ] to each candidate row [h*, ḣ*, ...] of (n, D)."""
    h, hd = float(s_now[0]), float(s_now[1])
    hs, hds = candidates[:, 0], candidates[:, 1]
    h_stop = h + np.sign(hd) * hd ** 2 / (2 * acc)
    h_run = hs - np.sign(hds) * hds ** 2 / (2 * acc)
    dist = np.abs(h_run - h_stop)
    # Accelerate, cruise at v_max if the distance allows, brake: the time of a trapezoid profile.
    short = dist < v_max ** 2 / acc
    travel = np.where(short, 2 * np.sqrt(dist / acc), dist / v_max + v_max / acc)
    return abs(hd) / acc + travel + np.abs(hds) / acc


def flight_select(gp, candidates, s_now, acc: float, v_max: float, t0: float):
    """(index, score) of the candidate with the most information gain per second of flight."""
    score = information_gain(gp, candidates).sum(axis=1) / (flight_time(s_now, candidates, acc, v_max) + t0)
    q = int(np.argmax(score))
    return q, float(score[q])
