"""Teaching figure: λ_k and u_k of the three schemes started at x̄ (adjoint invariance).

    python analysis/adjoints.py [--quick] [--N 10] [--out DIR]
"""

from pathlib import Path

import lqempc as lq

from _common import parser


def main():
    p = parser(__doc__)
    p.add_argument("--N", type=int, default=10)
    a = p.parse_args()
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    inv = lq.adjoint_invariance(prob, a.N, steady_state=ss)
    for s, r in inv.items():
        print(f"({s}) u0 = {r.u0[0]:.6f}  |u0-ū| = {r.u0_error:.2e}  |λ0-λ̄| = {r.lam0_error:.3g} "
              f"(observable part {r.lam0_error_observable:.2e}, canonical {r.lam0_error_canonical:.2e})  "
              f"invariant = {r.invariant}  "
              f"LQ prediction = {r.predicted_invariant}")
    Path(a.out).mkdir(parents=True, exist_ok=True)
    lq.plotting.plot_adjoints({s.value: r for s, r in inv.items()}, ss.lam, ss.u, raw=True).savefig(
        Path(a.out) / "adjoints.png", dpi=100)


if __name__ == "__main__":
    main()
