"""The assumption report of a built-in model.

    python analysis/assumptions.py [--quick] [--model cstr|lq_example|bound_active] [--N 10]
"""

import lqempc as lq

from _common import parser


def main():
    p = parser(__doc__)
    p.add_argument("--model", default="cstr")
    p.add_argument("--N", type=int, default=10)
    a = p.parse_args()
    prob = getattr(lq.models, a.model)()
    print(lq.check_assumptions(prob, N=a.N, compare=not a.quick))


if __name__ == "__main__":
    main()
