"""The Validation page's study of the paper: lqempc's Table 1 and report beside the paper's (docs/validation/).

    python analysis/validation.py [--quick] [--out DIR] [--docs]

Runs ``lqempc reproduce`` (the library's :func:`lqempc.study.reproduce.reproduce`) into DIR and writes its
report, headed by the command, the date and the machine, to DIR/paper.md and, with --docs, to
docs/validation/paper.md (the Validation page includes it; never edited by hand).
"""

import pathlib
import re

from lqempc.core.machine import stamp
from lqempc.study.reproduce import reproduce

from _common import parser

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs" / "validation"


def page(report_md: str, command: str) -> str:
    """The report as a section of the Validation page: headings one level down, figures left out (they are
    files of the study's folder), the run's stamp first."""
    lines = []
    for line in report_md.splitlines():
        if line.startswith("!["):
            continue
        if line.startswith("# "):
            lines += ["## The paper's study: `lqempc reproduce`", "", stamp(command), ""]
            continue
        lines.append(re.sub(r"^(#+) ", lambda m: "#" + m[1] + " ", line))
    return "\n".join(lines).rstrip() + "\n"


def main():
    p = parser(__doc__)
    p.add_argument("--docs", action="store_true", help="also write docs/validation/paper.md")
    a = p.parse_args()
    out = pathlib.Path(a.out) / "validation"
    reproduce(out, quick=a.quick, quiet=True)
    text = page((out / "report.md").read_text(), "python analysis/validation.py" + (" --quick" if a.quick else ""))
    (out / "paper.md").write_text(text)
    if a.docs:
        DOCS.mkdir(parents=True, exist_ok=True)
        (DOCS / "paper.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
