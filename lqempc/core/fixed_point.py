r"""The eventual state of a closed loop, reached by extrapolating its own iteration.

A converging EMPC closed loop :math:`\hat x_{i+1} = \Phi(\hat x_i) = f(\hat x_i, \kappa_N(\hat x_i))`
ends at a fixed point :math:`x^\star = \Phi(x^\star)` (the paper's eventual
deviation is :math:`|x^\star - \bar x|`), and it approaches it linearly:
:math:`\hat x_{i+1} - x^\star \approx M(\hat x_i - x^\star)`, :math:`M = \Phi'(x^\star)`.
Where :math:`M` has a slow mode (the paper's reactor: its uncontrollable
mode contracts by 0.88 per step, the next by 0.73), the plain loop needs
:math:`\log(\mathrm{tol})/\log r` steps, each an OCP solve: 161 for the
reactor's scheme (ii) at N = 10 to :math:`10^{-10}`, 314 for van de Vusse.

:class:`Steffensen` watches the loop and, once the last differences of the
states fit a linear iteration with at most three contracting modes, proposes
that iteration's limit (minimal polynomial extrapolation; with one mode,
Aitken's :math:`\Delta^2`).  The loop goes on from there and stops, as
without acceleration, only where one closed-loop step moves the state by at
most ``fixed_point_tol``: the end state is a fixed point of :math:`\Phi` in
every case, verified by :math:`\Phi` itself.  States are gathered again after
each jump (Steffensen's method).

A fit alone proves little: with :math:`k = n_x` modes any :math:`k + 2`
states fit exactly.  So the same fit must hold on the window one state
earlier and give the same limit (to 1 % of the jump): on a limit cycle the
two disagree, and nothing is proposed.  This was found on the
Rosenzweig–MacArthur predator–prey model with harvest, whose scheme (ii)
closed loop at N = 8 from (3.5, 0.5) circles a limit cycle (still moving by
0.88 a step after 3000 steps): fitted on one window only, a jump landed on
the fixed point (2.19, 1.44) and the loop stopped there, a fixed point it
never reaches.

Measured (``simulate_closed_loop(..., fixed_point_tol=1e-10)``, plain →
accelerated steps, the end states within :math:`2\cdot 10^{-9}`): the reactor,
scheme (ii), N = 10 from (0.1, 0.2), 161 → 21; scheme (iii), N = 5, 147 → 20;
the chain at nx = 8, 156 → 126; van de Vusse, scheme (ii), N = 4 and 8, 314 →
137 and 242 → 65; the evaporator, N = 10, not settled in 400 steps → 131.

The trajectory of an accelerated loop is the plain closed loop from
:math:`\hat x_0` only up to the first jump; :attr:`lqempc.ClosedLoop.jumps`
names the extrapolated states.  It is an option
(``simulate_closed_loop(..., accelerate=True)``), which the studies take for
their eventual deviations.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

__all__ = ["Steffensen"]

#: a fit of the differences counts when its residual is below this fraction of the last difference
FIT = 1e-2
#: no extrapolation whose weights sum (in absolute value) beyond this: modes near 1 amplify every error
AMPLIFICATION = 1e3
#: every fitted mode must contract by this much (a mode at -1 is a period-2 cycle, not convergence)
R_MAX = 0.99
#: the limits extrapolated from two windows one state apart must agree to this fraction of the jump
AGREE = 1e-2
#: at most this many modes fitted
MAX_MODES = 3


class Steffensen:
    r"""Minimal polynomial extrapolation of a linearly converging sequence of states, restarted after each jump.

    Parameters
    ----------
    lo, hi : ndarray
        The state box; a proposal outside it is not made.
    tol : float
        The loop's fixed-point tolerance; differences at or below it propose nothing (the loop stops).

    Notes
    -----
    With the states :math:`x_0, \dots, x_{k+1}` since the last restart and
    their differences :math:`d_j = x_{j+1} - x_j`, the smallest
    :math:`k \le \min(n_x, 3)` is sought whose least-squares fit
    :math:`\sum_{j<k} c_j d_j + d_k \approx 0` leaves a residual below 1 %
    of :math:`|d_k|` (for :math:`k = 1`: the differences are collinear,
    :math:`d_1 \approx r d_0`).  With :math:`c_k = 1` and
    :math:`\gamma = c / \sum_j c_j` the proposal is
    :math:`x^\star = \sum_j \gamma_j x_j`, exact for a linear iteration
    with :math:`k` modes excited (for :math:`k = 1` it is Aitken's
    :math:`x_1 + r d_0/(1 - r)`).  The window one state earlier must fit the
    same number of modes and give a limit within 1 % of the jump.  It is
    declined unless every root of
    :math:`\sum_j c_j z^j` (the fitted modes) lies inside :math:`|z| < 0.99`
    (a root at :math:`-1` is a period-2 cycle, whose midpoint is no limit),
    where :math:`\sum_j |\gamma_j| > 1000` (a mode near 1 amplifies every
    error) and outside the box.

    Examples
    --------
    The linear iteration ``x ← x* + M (x - x*)`` with two real modes:

    >>> import numpy as np
    >>> M, xs = np.array([[0.9, 0.3], [0.0, 0.5]]), np.array([1.0, -1.0])
    >>> acc, x, steps = Steffensen(np.full(2, -10.0), np.full(2, 10.0), 1e-12), np.zeros(2), 0
    >>> acc.restart(x)
    >>> while steps < 200:
    ...     x_next, steps = xs + M @ (x - xs), steps + 1
    ...     if np.max(np.abs(x_next - x)) <= 1e-12:
    ...         break
    ...     jump = acc.propose(x_next)
    ...     x = x_next if jump is None else jump
    >>> bool(np.allclose(x_next, xs, atol=1e-11)), steps < 10
    (True, True)
    """

    def __init__(self, lo: np.ndarray, hi: np.ndarray, tol: float, scale: Optional[np.ndarray] = None):
        self.scale = np.ones(np.size(lo)) if scale is None else np.asarray(scale, float)
        # the states are kept over their scales: the fits, norms and the tolerance are units-free
        with np.errstate(invalid="ignore"):
            self.lo, self.hi = np.asarray(lo, float) / self.scale, np.asarray(hi, float) / self.scale
        self.tol = float(tol)
        self._states: list = []
        self.jumps = 0

    def restart(self, x: np.ndarray) -> None:
        self._states = [np.array(x, float) / self.scale]

    def propose(self, x: np.ndarray) -> Optional[np.ndarray]:
        """Record the next state of the loop; the extrapolated state, or None."""
        b = self._propose(np.asarray(x, float) / self.scale)
        return None if b is None else b * self.scale

    def _propose(self, x: np.ndarray) -> Optional[np.ndarray]:
        kmax = min(x.size, MAX_MODES)
        self._states = (self._states + [np.array(x, float)])[-(kmax + 3):]
        X = np.array(self._states)
        if len(X) < 4 or not np.max(np.abs(X[-1] - X[-2])) > self.tol:
            return None
        for k in range(1, min(kmax, len(X) - 3) + 1):
            # the same k modes must fit the window ending one state earlier, with the same limit
            a, b = _limit(X[-(k + 3):-1], k), _limit(X[-(k + 2):], k)
            if a is None or b is None:
                continue
            if np.linalg.norm(a - b) > AGREE * np.linalg.norm(b - X[-1]):
                return None
            if not (np.all(np.isfinite(b)) and np.all(b >= self.lo) and np.all(b <= self.hi)):
                return None
            self.jumps += 1
            self._states = [b]
            return b
        return None


def _limit(X: np.ndarray, k: int) -> Optional[np.ndarray]:
    """The limit of the linear iteration with ``k`` contracting modes that the states ``x_0..x_{k+1}`` fit
    (minimal polynomial extrapolation), or None where they fit none."""
    D = np.diff(X, axis=0)
    c = np.linalg.lstsq(D[:k].T, -D[k], rcond=None)[0]
    if np.linalg.norm(D[:k].T @ c + D[k]) > FIT * np.linalg.norm(D[k]):
        return None
    c = np.append(c, 1.0)
    if not np.all(np.abs(np.roots(c[::-1])) < R_MAX):  # every fitted mode contracts (no cycle, no growth)
        return None
    gamma = c / c.sum()
    if np.abs(gamma).sum() > AMPLIFICATION:
        return None
    return gamma @ X[:k + 1]
