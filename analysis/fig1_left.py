"""Figure 1 (left): minimal horizon N_x̄⁰(x̂) of scheme (i) over a grid of initial states.

    python analysis/fig1_left.py [--quick] [--tol 1e-6] [--out DIR]
"""

from pathlib import Path

import lqempc as lq
from lqempc.loops.horizon import min_time_map

from _common import parser


def main():
    p = parser(__doc__)
    p.add_argument("--tol", type=float, default=1e-6)
    a = p.parse_args()
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    n, N_max = (11, 20) if a.quick else (21, 30)
    G = lq.grid_states(prob, n)
    res = min_time_map(prob, G, N_max, steady_state=ss, tol=a.tol, serial=a.quick)
    Ns = [r.N for r in res]
    feas = [v for v in Ns if v is not None]
    print(f"tol {a.tol:g}: {len(feas)} of {len(G)} grid states reach x̄; largest N = {max(feas) if feas else None}")
    Path(a.out).mkdir(parents=True, exist_ok=True)
    lq.plotting.plot_min_time(G, Ns, a.tol, N_max, ss.x).savefig(Path(a.out) / "fig1_left.png", dpi=110)


if __name__ == "__main__":
    main()
