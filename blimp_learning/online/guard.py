"""The guard: how much of the GP's residual the published model uses, per output (docs/architecture.md §5).

After each conditioning, the newest GUARD_WINDOW transitions of the posterior are cross-validated
in GUARD_FOLDS blocks of consecutive ones: the GP's residual δ = g(x) at each from the posterior
without its block (``held_out_gp_mean``, closed form), against the observed residual
r = s' − (A0 s + B0 a), per output. The least-squares weight β̂ = Σδr / Σδ² says how much of δ the
data bear out; the model uses the residual scaled by w = clip(β̂ − guard_z·se(β̂), 0, 1). A weight
w ≤ β̂ lowers the expected squared error below the nominal model's whenever β̂ > 0 (the error is
quadratic in w with its minimum at β̂), so an output the GP does not improve stays nominal, and one
it improves moves to the GP as the evidence grows. Each output uses the residual that enters
through the actuators (``matched_residual``, the physical prior) unless its own residual leaves
less held-out squared error by guard_z standard errors (``better``): the flight's own held-out
rows cannot see extrapolation, and an own h residual chosen by the larger removed error was 2x
the nominal error on the box where the matched one was 0.67x (architecture §5). The current
posterior is cross-validated, not each transition scored by the model of its
time: those models' errors held ḣ's weight down, at 1.2-1.3x the error of the unguarded model at
60 and 120 s (docs/results/settings/guard).
"""
import numpy as np

# The guard's evidence: (GP residual, observed residual) of the newest GUARD_WINDOW transitions
# of the posterior per output, each GP residual predicted without its fold of GUARD_FOLDS
# consecutive ones; the weight is the lower guard_z-standard-error bound of their regression
# slope, 0 below GUARD_MIN of them. Folds of 100 transitions (25 s of flight) rather than 40:
# with 10 folds h reached 1.19x nominal in one of 20 realistic flights (bench_guard).
GUARD_WINDOW = 400
GUARD_FOLDS = 4
GUARD_MIN = 30
#: The held-out check (``cross_validate``) from two transitions per block on: a model 7x worse
#: than the nominal one shows long before the guard's evidence suffices.
CHECK_MIN = 2 * GUARD_FOLDS


def guard_weight(pairs, z: float = 1.0) -> float:
    """Weight in [0, 1] of a GP residual from (δ, r) pairs: the lower z-se bound of r ~ β δ."""
    if len(pairs) < GUARD_MIN:
        return 0.0
    d, r = np.array(pairs, dtype=float).T
    dd = float(d @ d)
    if not dd > 0:
        return 0.0
    beta = float(d @ r) / dd
    se = np.sqrt(np.sum((r - beta * d) ** 2) / (d.size - 1) / dd)
    return float(np.clip(beta - z * se, 0.0, 1.0))


def unguarded(model):
    """``model`` with each output's own full GP residual (weight 1, no mix), changed in place."""
    model.gp_weight, model.gp_mix = np.ones(model.n_state), np.eye(model.n_state)
    return model


def matched_residual(B0: np.ndarray) -> np.ndarray:
    """The projection B0 B0⁺ (n, n) of the GP's residuals onto the nominal actuator directions.

    A force the nominal model misses (drag, lift, asymmetric thrust) acts like a command error:
    it changes s' by B0 times an unknown input, so h's residual is (dt/2)·ḣ's. ḣ's residual is
    learned ~10x above its noise, h's is a tenth of it: through this row h learns from ḣ
    (measured, 20 seeds x 2 blimps: h 0.61-0.65x nominal at 120 s against 0.77-0.79x with its
    own residual alone, docs/results/settings/guard).
    """
    return B0 @ np.linalg.pinv(B0)


def held_out(model, S: np.ndarray, A: np.ndarray, S1: np.ndarray) -> np.ndarray:
    """The GP's mean (N, n) at each of the posterior's transitions S, A → S1 without its block.

    GUARD_FOLDS blocks of consecutive transitions (``DynamicsModel.held_out_gp_mean``); each
    output with its own full residual.
    """
    return model.held_out_gp_mean(S, A, S1, np.array_split(np.arange(len(S)), GUARD_FOLDS))


def guard_weights(model, S: np.ndarray, A: np.ndarray, S1: np.ndarray, B0: np.ndarray, z: float,
                  gp_held_out: np.ndarray = None) -> tuple:
    """(gp_weight (n,), gp_mix (n, n)) from the blocked cross-validation of ``model``'s posterior.

    Rows S, A, S1 are the posterior's newest transitions (at most GUARD_WINDOW). Per output, the
    matched GP residual (``matched_residual``) at its guard weight, or its own residual if that
    leaves less squared error on the held-out transitions by z standard errors (``better``).
    ``gp_held_out``: ``held_out`` of these rows, if already computed.
    """
    n = S.shape[1]
    weight, mix = np.zeros(n), np.eye(n)
    if len(S) < GUARD_MIN:
        return weight, mix
    nominal = model.mean(S, A)
    gp = held_out(model, S, A, S1) if gp_held_out is None else gp_held_out
    delta, r = gp - nominal, S1 - nominal
    own, matched = np.eye(n), matched_residual(B0)
    for i in range(n):
        candidates = []
        for row in (matched[i], own[i]):
            pairs = np.column_stack([delta @ row, r[:, i]])
            w = guard_weight(pairs, z)
            candidates.append((w, row, (r[:, i] - w * (delta @ row)) ** 2))
        (w_m, row_m, e_m), (w_o, row_o, e_o) = candidates
        weight[i], mix[i] = (w_o, row_o) if better(e_m - e_o, z) else (w_m, row_m)
    return weight, mix


def better(d: np.ndarray, z: float) -> bool:
    """Whether the paired error differences d (matched − own, squared) favour own by z standard errors."""
    if len(d) < 2:
        return False
    return float(d.mean() - z * d.std(ddof=1) / np.sqrt(len(d))) > 0


def held_out_rmse(gp_held_out: np.ndarray, nominal: np.ndarray, S1: np.ndarray, weight: np.ndarray,
                  mix: np.ndarray) -> tuple:
    """(published model's, nominal model's) RMSE (n,) each on the held-out transitions → S1.

    ``gp_held_out``: ``held_out``; ``nominal``: the nominal model's prediction A0 s + B0 a. The
    published mean is the nominal one plus the GP's residual mixed by ``mix`` and scaled by
    ``weight`` (the guard's; ones and the identity for the full GP, whatever its mean function).
    """
    published = nominal + ((gp_held_out - nominal) @ mix.T) * weight
    return (np.sqrt(np.mean((S1 - published) ** 2, axis=0)), np.sqrt(np.mean((S1 - nominal) ** 2, axis=0)))


def cross_validate(model, S: np.ndarray, A: np.ndarray, S1: np.ndarray, nominal: np.ndarray,
                   B0: np.ndarray = None, z: float = None) -> tuple:
    """(gp_weight, gp_mix, held-out RMSE) from one blocked cross-validation of the rows S, A → S1.

    The guard's weights (``guard_weights``) when ``B0`` and ``z`` are given, else ``model``'s
    own; the held-out RMSE (``held_out_rmse``: published, nominal; ``nominal`` the nominal
    model's prediction of the rows), None below CHECK_MIN rows.
    """
    gp = held_out(model, S, A, S1) if len(S) >= CHECK_MIN else None
    weight, mix = model.gp_weight, model.gp_mix
    if B0 is not None:
        weight, mix = guard_weights(model, S, A, S1, B0, z, gp)
    return weight, mix, None if gp is None else held_out_rmse(gp, nominal, S1, weight, mix)
