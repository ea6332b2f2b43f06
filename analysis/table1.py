"""Table 1 of the paper for all three schemes (runs the whole study; see lqempc reproduce).

    python analysis/table1.py [--quick] [--out DIR]
"""

import lqempc.study.reproduce as rp

from _common import parser


def main():
    a = parser(__doc__).parse_args()
    rep = rp.reproduce(a.out, quick=a.quick, quiet=True)
    print(rp.table1_markdown(rep, paper=True))


if __name__ == "__main__":
    main()
