"""Initial guesses of the periodic problem: phase-shifted sinusoids over the input box, states simulated."""

from __future__ import annotations

import numpy as np

from ..noise import quiet
from ..model.problem import EconomicOCP

__all__ = ["sinusoidal_guesses", "simulate_periodic_input", "repeated"]


def simulate_periodic_input(prob: EconomicOCP, x0: np.ndarray, U: np.ndarray, cycles: int = 4) -> np.ndarray:
    """States over the last of ``cycles`` periods of the input ``U`` (``(P, nu)``) from ``x0``, clipped to
    the state bounds; ``x0`` repeated where the simulation leaves the model's domain (NaN)."""
    P = U.shape[0]
    x = np.asarray(x0, float).copy()
    X = np.tile(x, (P, 1))
    try:
        with quiet():
            for _ in range(cycles):
                for k in range(P):
                    X[k] = x
                    x = np.clip(np.asarray(prob.f(x, U[k]), float).reshape(-1), prob.x_lb, prob.x_ub)
    except RuntimeError:  # an integrator outside its domain
        return np.tile(np.asarray(x0, float), (P, 1))
    return X if np.all(np.isfinite(X)) else np.tile(np.asarray(x0, float), (P, 1))


def sinusoidal_guesses(prob: EconomicOCP, P: int, x0: np.ndarray, n_phases: int = 4,
                       amplitude: float = 0.45) -> list[tuple[np.ndarray, np.ndarray]]:
    r"""``n_phases`` guesses ``(X, U)`` of period ``P``, the input a sinusoid over the input box.

    Notes
    -----
    With the input box :math:`[l, h]` of :meth:`lqempc.EconomicOCP.sampling_box`
    (bounds where finite), guess :math:`i` is

    .. math:: u_{k,j} = \tfrac12 (l_j + h_j) + a (h_j - l_j)
              \sin\!\Big(\frac{2\pi k}{P} + \frac{2\pi (i + 1/2)}{n} + \frac{\pi j}{2}\Big),

    input :math:`j` a quarter period behind input :math:`j - 1` (the half step
    in :math:`i` keeps a period of 2 from sampling the sinusoid at its zeros);
    its states are the last of four periods simulated from ``x0``.
    """
    lo, hi = prob.sampling_box()
    ulo, uhi = lo[prob.nx:], hi[prob.nx:]
    k = np.arange(P)[:, None]
    j = np.arange(prob.nu)[None, :]
    out = []
    for i in range(n_phases):
        U = 0.5 * (ulo + uhi) + amplitude * (uhi - ulo) * np.sin(2 * np.pi * k / P + 2 * np.pi * (i + 0.5) / n_phases
                                                                 + 0.5 * np.pi * j)
        U = np.clip(U, prob.u_lb, prob.u_ub)
        out.append((simulate_periodic_input(prob, x0, U), U))
    return out


def repeated(X: np.ndarray, U: np.ndarray, times: int) -> tuple[np.ndarray, np.ndarray]:
    """An orbit of period ``d`` as a guess of period ``d · times`` (the same orbit, gone round ``times`` times)."""
    return np.tile(X, (times, 1)), np.tile(U, (times, 1))
