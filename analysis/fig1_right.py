"""Figure 1 (right): eventual deviation ρ(N) of scheme (ii) with an exponential fit.

    python analysis/fig1_right.py [--quick] [--out DIR]
"""

from pathlib import Path

import lqempc as lq

from _common import parser


def main():
    a = parser(__doc__).parse_args()
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    Ns = range(1, 7 if a.quick else 21)
    X0 = lq.sobol_states(prob, 2 if a.quick else 4, seed=0)
    hs = lq.stabilizing_horizon(prob, "ii", X0, Ns, steady_state=ss, serial=a.quick)
    d = hs.deviations()
    fit = hs.fit()
    for N, r in d.items():
        print(f"N = {N:2d}  rho = {r:.4g}")
    print(f"fit: rho ≈ {fit['c']:.4g} exp(-{fit['a']:.4g} N)   (paper: 7.6e-2 exp(-0.29 N))")
    Path(a.out).mkdir(parents=True, exist_ok=True)
    lq.plotting.plot_deviation_fit(list(d), list(d.values()), fit).savefig(Path(a.out) / "fig1_right.png", dpi=110)


if __name__ == "__main__":
    main()
