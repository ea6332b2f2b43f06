"""Markdown pieces of a report (:mod:`lqempc.core.markdown`, where the periodic study's section finds them too)."""

from ..core.markdown import cell, num, plural, table, vec, yes_no

__all__ = ["cell", "table", "num", "vec", "plural", "yes_no"]
