"""Robust, regularised, joint-limited Gauss-Newton steps (paper eq. 27 and beyond).

Eq. 27 solves the brightness-constancy system M ΔΦ = −I_t in the least-squares sense,
ΔΦ = −(MᵀM)⁻¹MᵀI_t. Here every residual block (brightness, silhouette) carries IRLS weights
of a robust loss (an occluding arm, a shadow, a mis-segmented pixel must not pull a chain),
a Gaussian prior adds its information matrix, the step is bounded (trust region), and the
new angles are projected onto the joint limits.
"""

from __future__ import annotations

import numpy as np


def robust_weights(r: np.ndarray, loss: str, huber_k: float = 1.5, tukey_c: float = 4.685) -> np.ndarray:
    """IRLS weights of residuals `r` (already divided by their scale), same shape.

    'huber': 1 inside ±k, k/|r| beyond; 'tukey': (1 − (r/c)²)² inside ±c, 0 beyond.
    """
    a = np.abs(r)
    if loss == "huber":
        return np.where(a <= huber_k, 1.0, huber_k / np.maximum(a, 1e-12))
    if loss == "tukey":
        u = np.clip(a / tukey_c, 0.0, 1.0)
        return (1.0 - u * u) ** 2
    raise ValueError(f"robust loss {loss!r}; valid: huber, tukey")


def robust_scale(r: np.ndarray, floor: float) -> float:
    """1.4826 · median |r| (the MAD spread of zero-centred residuals), at least `floor`."""
    if r.size == 0:
        return floor
    return max(1.4826 * float(np.median(np.abs(r))), floor)


class NormalEquations:
    """Accumulates JᵀWJ and JᵀWr over residual blocks for the active parameters."""

    def __init__(self, n: int):
        self.h = np.zeros((n, n))
        self.g = np.zeros(n)
        self.cost = 0.0
        self.rows = 0

    def add(self, jac: np.ndarray, r: np.ndarray, w: np.ndarray | None = None) -> None:
        """Add rows r (R,) with Jacobian jac (R, n) and weights w (R,)."""
        if len(r) == 0:
            return
        wj = jac if w is None else jac * w[:, None]
        self.h += wj.T @ jac
        self.g += wj.T @ r
        self.cost += float(np.sum((r * r) if w is None else w * r * r))
        self.rows += len(r)

    def add_prior(self, index: np.ndarray, r: np.ndarray, sigma: np.ndarray) -> None:
        """Add independent Gaussian prior rows (q[index] − mean)/σ with residual r = q − mean."""
        inv = 1.0 / np.asarray(sigma, dtype=np.float64) ** 2
        self.h[index, index] += inv
        self.g[index] += inv * r
        self.cost += float(np.sum(inv * r * r))

    def step(self, damping: float = 1e-6) -> np.ndarray:
        """Δq = −(H + λ·diag(H))⁻¹ g (Levenberg damping, tiny by default)."""
        h = self.h + damping * np.diag(np.maximum(np.diag(self.h), 1e-9))
        try:
            return -np.linalg.solve(h, self.g)
        except np.linalg.LinAlgError:
            return -np.linalg.lstsq(h, self.g, rcond=None)[0]


def bounded_update(q: np.ndarray, dq: np.ndarray, active: np.ndarray, step_limit: np.ndarray,
                   lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """q with `dq` added on `active`, each component clipped to ±step_limit, then to [lower, upper]."""
    out = np.array(q, dtype=np.float64)
    d = np.clip(dq, -step_limit[active], step_limit[active])
    out[active] = np.clip(out[active] + d, lower[active], upper[active])
    return out


__all__ = ["NormalEquations", "bounded_update", "robust_scale", "robust_weights"]
