r"""Adaptive fusion of the potential fields (Hong et al., Drones 2025, section 3.3.3, Algorithm 1), pure numpy.

The fusion weights ``w`` are the mean of a Dirichlet distribution with parameters ``alpha``
(uniform start).  After each rollout past the warm-up:

1. ``rho_f`` = Pearson correlation between the potentials ``phi_f(s_t)`` and the advantages ``A_t``
   over the rollout (:func:`correlations`);
2. clip: ``rho_f <- max(rho_f, 0)``; if every ``rho_f`` is then 0, ``alpha`` is left unchanged;
3. normalise: ``rho_f <- rho_f / sum_f rho_f``;
4. ``alpha_f <- alpha_f + eta * rho_f`` (:func:`fusion_update`);
5. ``w_f = alpha_f / sum_f alpha_f`` (:func:`dirichlet_mean`).

The shaped reward of a transition is

.. math:: F(s, s') = k \sum_f w_f \big(\gamma \phi_f(s') - \phi_f(s)\big)

(:func:`shaping_reward`), with ``phi(s') = 0`` when ``s'`` is terminal (the caller passes zeros),
so that the discounted sum over an episode telescopes to ``k sum_f w_f (gamma^T phi_f(s_T) -
phi_f(s_0))`` (Ng et al. 1999).  No function mutates its inputs.
"""

from __future__ import annotations

import math

import numpy as np

from sb3_mprs._validation import check_real

_VARIANCE_RTOL = 1e-12  # a spread below this fraction of the data's magnitude counts as constant


def pearson(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson correlation coefficient of paired samples, robust to degenerate data.

    Pairs where either value is non-finite are dropped.  The result is 0.0 (no evidence either
    way) when fewer than 2 pairs remain or when either sample is constant up to rounding
    (standard deviation at most ``1e-12`` times its largest magnitude); it is never NaN and lies
    in ``[-1, 1]``.

    :param x: samples, any shape
    :param y: samples paired with ``x``, the same shape
    :return: the correlation coefficient
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise ValueError(f"pearson needs paired samples of the same size, got {x.size} and {y.size}")
    keep = np.isfinite(x) & np.isfinite(y)
    if not keep.all():
        x, y = x[keep], y[keep]
    if x.size < 2:
        return 0.0
    # rho is scale invariant: dividing by the largest magnitude avoids overflow and underflow
    x_scale, y_scale = float(np.abs(x).max()), float(np.abs(y).max())
    if x_scale == 0.0 or y_scale == 0.0:
        return 0.0
    dx = x / x_scale
    dx -= dx.mean()
    dy = y / y_scale
    dy -= dy.mean()
    sxx, syy = float(dx @ dx), float(dy @ dy)
    constant = _VARIANCE_RTOL**2 * x.size  # std <= 1e-12 x the largest magnitude
    if sxx <= constant or syy <= constant:
        return 0.0
    rho = float(dx @ dy) / (math.sqrt(sxx) * math.sqrt(syy))
    return min(1.0, max(-1.0, rho))


def correlations(potentials: np.ndarray, advantages: np.ndarray) -> np.ndarray:
    """Pearson correlation of each field's potential with the advantages (:func:`pearson`).

    :param potentials: ``(T, F)``, the potential of each field at each sample
    :param advantages: ``(T,)``, the advantage of each sample
    :return: ``(F,)``, one coefficient per field, each in ``[-1, 1]``
    """
    potentials = np.asarray(potentials, dtype=np.float64)
    advantages = np.asarray(advantages, dtype=np.float64)
    if potentials.ndim != 2:
        raise ValueError(f"potentials must have shape (T, F), got {potentials.shape}")
    if advantages.shape != potentials.shape[:1]:
        raise ValueError(
            f"advantages must have shape (T,) = ({potentials.shape[0]},) to match potentials "
            f"{potentials.shape}, got {advantages.shape}; flatten the rollout buffer's (n_steps, n_envs) first"
        )
    return np.array([pearson(potentials[:, f], advantages) for f in range(potentials.shape[1])])


def fusion_update(
    alpha: np.ndarray, potentials: np.ndarray, advantages: np.ndarray, eta: float
) -> tuple[np.ndarray, np.ndarray]:
    """One step of Algorithm 1: move the Dirichlet parameters towards the fields that track the advantage.

    ``rho = correlations(potentials, advantages)``; the clipped ``max(rho, 0)`` is normalised to sum
    1 and ``alpha + eta * rho_norm`` returned.  If no field correlates positively, ``alpha`` is
    returned unchanged (as a copy).

    :param alpha: ``(F,)`` Dirichlet parameters, finite and ``> 0``
    :param potentials: ``(T, F)``, the potential of each field at each sample
    :param advantages: ``(T,)``, the advantage of each sample
    :param eta: learning rate ``>= 0``
    :return: ``(new_alpha, rho)``, the updated parameters (a new array) and the raw, unclipped
        correlations ``(F,)``
    """
    alpha = _check_alpha(alpha)
    check_real("eta", eta, 0.0)
    potentials = np.asarray(potentials)
    if potentials.ndim != 2 or potentials.shape[1] != alpha.size:
        raise ValueError(
            f"potentials must have shape (T, F) with F = {alpha.size} (the size of alpha), got {potentials.shape}"
        )
    rho = correlations(potentials, advantages)
    positive = np.maximum(rho, 0.0)
    total = positive.sum()
    if total <= 0.0:
        return alpha.copy(), rho
    return alpha + eta * (positive / total), rho


def dirichlet_mean(alpha: np.ndarray) -> np.ndarray:
    """Mean of a Dirichlet distribution, the fusion weights ``w = alpha / sum(alpha)``.

    :param alpha: ``(F,)`` Dirichlet parameters, finite and ``> 0``
    :return: ``(F,)`` weights, positive and summing to 1 (a new array)
    """
    alpha = _check_alpha(alpha)
    return alpha / alpha.sum()


def fused_potential(phi: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Fused potential ``sum_f w_f phi_f`` of each state.

    :param phi: ``(..., F)``, the potential of each field
    :param weights: ``(F,)`` fusion weights, finite
    :return: ``(...)``, the fused potential of each state
    """
    phi = np.asarray(phi, dtype=np.float64)
    weights = check_weights(weights)
    if phi.ndim < 1 or phi.shape[-1] != weights.size:
        raise ValueError(f"phi must have shape (..., F) with F = {weights.size} (the size of weights), got {phi.shape}")
    return phi @ weights


def shaping_reward(
    phi: np.ndarray, phi_next: np.ndarray, weights: np.ndarray | None, gamma: float, scale: float
) -> np.ndarray:
    """Potential-based shaping reward ``scale * sum_f w_f (gamma * phi_next_f - phi_f)``.

    With ``weights=None`` the potentials are fused ones, ``Phi = sum_f w_f phi_f``
    (:func:`fused_potential`), and the reward is ``scale * (gamma * Phi_next - Phi)``: the form of
    dynamic PBRS, where ``Phi(s)`` was fused with the weights in force when ``s`` was reached and
    ``Phi(s')`` with the current ones.  Pass ``phi_next = 0`` for a transition into a true terminal
    state (never for a truncation).

    :param phi: ``(..., F)``, potentials of the states ``s`` (``(...)`` fused ones with ``weights=None``)
    :param phi_next: potentials of the next states ``s'``, the shape of ``phi``
    :param weights: ``(F,)`` fusion weights, finite; ``None`` for fused potentials
    :param gamma: discount factor in ``[0, 1]``
    :param scale: shaping scale ``k``, finite
    :return: ``(...)``, the shaping reward of each transition
    """
    phi = np.asarray(phi, dtype=np.float64)
    phi_next = np.asarray(phi_next, dtype=np.float64)
    check_real("gamma", gamma, 0.0, 1.0)
    check_real("scale", scale)
    if weights is None:
        if phi.shape != phi_next.shape:
            raise ValueError(
                f"fused potentials phi and phi_next must have the same shape, got {phi.shape} and {phi_next.shape}"
            )
        return scale * (gamma * phi_next - phi)
    weights = check_weights(weights)
    if phi.shape != phi_next.shape or phi.ndim < 1 or phi.shape[-1] != weights.size:
        raise ValueError(
            f"phi and phi_next must have the same shape (..., F) with F = {weights.size} (the size of "
            f"weights), got {phi.shape} and {phi_next.shape}"
        )
    return scale * ((gamma * phi_next - phi) @ weights)


def check_weights(weights: np.ndarray) -> np.ndarray:
    """``weights`` as a float array, checked to be 1-D and finite (a ``ValueError`` otherwise)."""
    weights = np.asarray(weights, dtype=np.float64)
    if weights.ndim != 1 or not np.isfinite(weights).all():
        raise ValueError(f"weights must be a finite 1-D array (F,), got shape {weights.shape}: {weights}")
    return weights


def _check_alpha(alpha: np.ndarray) -> np.ndarray:
    """``alpha`` as a float array, checked to be 1-D, non-empty, finite and positive."""
    alpha = np.asarray(alpha, dtype=np.float64)
    if alpha.ndim != 1 or alpha.size == 0:
        raise ValueError(f"alpha must be a non-empty 1-D array (F,), got shape {alpha.shape}")
    if not (np.isfinite(alpha).all() and (alpha > 0).all()):
        raise ValueError(f"alpha must be finite and > 0 (Dirichlet parameters), got {alpha}")
    return alpha
