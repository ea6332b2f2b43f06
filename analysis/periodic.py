"""Periodic operation of the two models where an orbit beats the steady state (the README's table).

    python analysis/periodic.py [--quick] [--periods 1:12] [--out DIR] [--docs]

Runs ``lq.periodic_study`` on Bailey's reactor and the ethylene oxide reactor
and writes each report section (Markdown), its ``to_dict()`` (JSON) and the
orbit figure to DIR; with --docs also the sections, headed by the command, the
date and the machine, and the figures to docs/validation/ (the Validation page
includes them; never edited by hand).
"""

import json
import pathlib

import lqempc as lq
from lqempc.core.machine import stamp

from _common import parser

MODELS = {"bailey": lambda: lq.models.bailey(method="rk4", steps=25),
          "ethylene_oxide": lambda: lq.models.ethylene_oxide(T_c=1.1)}


def main():
    p = parser(__doc__)
    p.add_argument("--periods", default="1:12", help="periods searched (default 1:12)")
    p.add_argument("--docs", action="store_true", help="also write docs/validation/periodic_*.md")
    a = p.parse_args()
    docs = pathlib.Path(__file__).resolve().parent.parent / "docs" / "validation"
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, make in MODELS.items():
        prob = make()
        ss = lq.solve_steady_state(prob)
        st = lq.periodic_study(prob, ss, a.periods, quick=a.quick, N=10)
        d = st.to_dict()
        fig = None
        if st.orbit is not None and st.search is not None and st.search.beats:
            fig = lq.plot_orbit(st.orbit, ss, out / f"orbit_{name}.png").name
        (out / f"periodic_{name}.json").write_text(json.dumps(d, default=str, indent=1))
        md = "\n".join(lq.periodic_markdown(d, figure=fig)) + "\n"
        (out / f"periodic_{name}.md").write_text(md)
        if a.docs:
            docs.mkdir(parents=True, exist_ok=True)
            command = f"python analysis/periodic.py --periods {a.periods}" + (" --quick" if a.quick else "")
            # the figure's path is read from the page that includes this file (docs/validation.md)
            page = "\n".join(lq.periodic_markdown(d, figure=f"validation/{fig}" if fig else None)) + "\n"
            head = page.splitlines()[0].lstrip("#").strip()
            body = "\n".join(page.splitlines()[1:])
            (docs / f"periodic_{name}.md").write_text(
                f"### {head}: `{name}`\n\n{stamp(command)} The study took {st.time_s:.0f} s.\n\n"
                + body.replace("\n## ", "\n#### ").replace("\n### ", "\n#### ") + "\n")
            if fig:
                (docs / fig).write_bytes((out / fig).read_bytes())
        print(f"{name}: {st.time_s:.1f} s -> {out / f'periodic_{name}.md'}", flush=True)


if __name__ == "__main__":
    main()
