"""LQ-OCP versus nonlinear OCP: error against |x̂ - x̄| and fitted orders (Assumption 3(iii)).

    python analysis/lq_errors.py [--quick] [--N 10] [--out DIR]
"""

from pathlib import Path

import numpy as np

import lqempc as lq

from _common import parser


def main():
    p = parser(__doc__)
    p.add_argument("--N", type=int, default=10)
    a = p.parse_args()
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    radii = np.geomspace(0.1, 0.001, 4 if a.quick else 8)
    cmps = []
    for s in lq.Scheme:
        c = lq.compare_lq_nl(prob, a.N, s, steady_state=ss, radii=radii)
        cmps.append(c)
        print(f"({s}) orders: " + ", ".join(f"{k} {c.order[k]:.2f}" for k in ("x", "u", "lam"))
              + f"; failed solves {len(c.failures)}")
    Path(a.out).mkdir(parents=True, exist_ok=True)
    lq.plotting.plot_lq_errors([cmps[2], cmps[1]]).savefig(Path(a.out) / "lq_errors.png", dpi=110)


if __name__ == "__main__":
    main()
