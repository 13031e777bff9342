"""Information-gain scores of candidate state-actions (docs/architecture.md §5; paper §IV).

IVM score (Lawrence, Seeger & Herbrich 2003): observing output i at x reduces the entropy of the
posterior by Δ_i(x) = ½ log(1 + var_i(x)/σ_i²). The joint score of observing all m outputs at
x is ½ log det(I + Σ_x Σ_n⁻¹), with Σ_x the m×m predictive cross-covariance and Σ_n = diag(σ²).
"""
import numpy as np


def gp_of(model):
    """The MOGP inside a DynamicsModel, or the model itself."""
    return getattr(model, 'gp', model)


def information_gain(model, candidates) -> np.ndarray:
    """Δ_i(x) = ½ log(1 + var_i(x)/σ_i²) for candidates (n, D): (n, m). Vectorised."""
    gp = gp_of(model)
    _, var = gp.predict(candidates)
    return 0.5 * np.log1p(var / gp.noise_var[None, :])


def joint_gain(cov: np.ndarray, noise_var: np.ndarray) -> np.ndarray:
    """½ log det(I + Σ_x Σ_n⁻¹) for stacked cross-covariances cov (n, m, m): (n,)."""
    s = 1.0 / np.sqrt(noise_var)
    scaled = cov * s[None, :, None] * s[None, None, :]   # Σ_n^{-½} Σ_x Σ_n^{-½}, symmetric
    m = cov.shape[-1]
    sign, logdet = np.linalg.slogdet(np.eye(m)[None] + scaled)
    return 0.5 * np.where(sign > 0, logdet, 0.0)
