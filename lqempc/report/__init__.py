"""``report.md`` and ``report.html`` from ``report.json``: one section per stage, "not computed" where a stage
failed, the run table last.

- :mod:`.format`: escaped cells, tables, numbers;
- :mod:`.table1`: Table 1 and what its rows mean;
- :mod:`.sections`: the other sections;
- :mod:`.html`: the self-contained HTML page.
"""

from __future__ import annotations

from . import outlook, sections
from .html import render_html
from .sections import CHECKS_EXPLAINED
from .table1 import PAPER, table1_markdown, table1_section

__all__ = ["render_markdown", "render_html", "table1_markdown", "PAPER", "CHECKS_EXPLAINED"]


def render_markdown(rep: dict, paper: bool) -> str:
    """The whole ``report.md``."""
    L = [f"# lqempc report: {rep.get('model', '?')}", ""]
    ok = rep.get("stages", {}).get("steady state", {}).get("status") == "done"
    t1 = lambda r, p: table1_section(r, p, sections.not_computed)
    body = (sections.steady_state, t1, sections.assumptions, sections.lq_vs_nl, sections.invariance,
            sections.periodic, outlook.feasible_sets, outlook.performance)
    if not ok:  # without a steady state nothing else
        body = (sections.steady_state,)
    for section in (*body, sections.run):
        L += section(rep, paper)
    return "\n".join(L)
