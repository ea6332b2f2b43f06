"""No LaTeX label of the paper is printed as if it were a name (issue 21, item 12).

The paper's source names its equations ``\\label{eq:lqr_ocp}``, ``\\label{eq:NCO_bnd}``, …;
a reader of the compiled paper sees "(8)" and "(9d)" instead.  lqempc cites the
numbers (``tests/data/paper_labels.json`` maps every label to its number; the
conventions page shows the equations).  These tests look for a bare label in
everything a reader of lqempc sees: the docstrings of every module, class and
function, the tutorials' cells, a rendered report, the command line's help and
the README and docs pages; and they check that no API summary is cut short.
"""

from __future__ import annotations

import importlib
import inspect
import json
import pathlib
import pkgutil
import re
import subprocess
import sys

import nbformat
import pytest

import lqempc

ROOT = pathlib.Path(__file__).resolve().parent.parent
DATA = json.loads((ROOT / "tests" / "data" / "paper_labels.json").read_text())
LABELS: dict = DATA["labels"]
AMBIGUOUS = set(DATA["ambiguous"])
# the paper's LaTeX source: shared/paper/ beside the checkout (as CI lays it out)
PAPER_TEX = sorted((ROOT.parent / "shared" / "paper").glob("*.tex"))

# a citation: "eq. X", "eqs. X", "equation (X", "Assumption X", "Section X", "Table X", …
_CONTEXT = (r"(?:eqs?\.|eqn\.|equations?|assumptions?|theorems?|thm\.|definitions?|def\.|sections?|sec\.|"
            r"tables?|tab\.|figures?|fig\.)\s*\(?\s*")


def _patterns():
    out = []
    for label in LABELS:
        name = label.split(":", 1)[1]
        # the full label, "eq:lqr_ocp", anywhere
        out.append((label, re.compile(r"(?<![\w:])" + re.escape(label) + r"(?!\w)")))
        if label in AMBIGUOUS:
            # "SOP", "KKT", "results", "Examples", … are words: a label only where cited as one
            out.append((label, re.compile(r"(?i:" + _CONTEXT + r")" + re.escape(name) + r"(?!\w)")))
        else:
            # "lqr_ocp", "NCO_bnd", "invarianceEMPC", … are nothing but labels
            out.append((label, re.compile(r"(?<![\w.])" + re.escape(name) + r"(?!\w)")))
    return out


PATTERNS = _patterns()


def bare_labels(text: str) -> list:
    """``(label, the text found, its context)`` for every label of the paper that ``text`` prints."""
    hits = []
    for label, pat in PATTERNS:
        for m in pat.finditer(text):
            hits.append((label, m.group(0), text[max(0, m.start() - 50):m.end() + 30].replace("\n", " ")))
    return hits


def _report(where: str, hits: list) -> str:
    return f"{where}: " + "; ".join(f"{lab} as {found!r} in …{ctx}…" for lab, found, ctx in hits)


# ---------------------------------------------------------------------------------------------------------
# the label list and the detector


def test_the_label_list_is_the_papers():
    """Every ``\\label`` of the paper's source has a number here, and no other; the words are those of its text."""
    if not PAPER_TEX:
        pytest.skip("the paper's LaTeX source (shared/paper/*.tex beside the checkout) is not here")
    tex = "\n".join(p.read_text(errors="replace") for p in PAPER_TEX)
    assert set(re.findall(r"\\label\{([^}]*)\}", tex)) == set(LABELS)
    prose = re.sub(r"\\(label|ref|eqref|cite)\{[^}]*\}", " ", tex)
    prose = re.sub(r"(?m)%.*$", "", prose)
    words = {w.lower() for w in re.findall(r"[A-Za-z]+", prose)}
    assert AMBIGUOUS == {lab for lab in LABELS if lab.split(":", 1)[1].lower() in words}
    # the numbering: equations in order, a subequations block (n) with lines (na), (nb), …
    assert LABELS["eq:original_ocp"] == "eq. (1)" and LABELS["eq:original_ocp_pc"] == "eq. (1d)"
    assert LABELS["eq:lqr_ocp"] == "eq. (8)" and LABELS["eq:NCO_bnd"] == "eq. (9d)"
    assert LABELS["eq:LQNCO"] == "eq. (12)" and LABELS["eq:ex_nonlin"] == "eq. (18)"
    assert LABELS["ass:localProp"] == "Assumption 3" and LABELS["thm:astab"] == "Theorem 3"


@pytest.mark.parametrize("text", [
    "The LQ approximation (eq. lqr_ocp).", "the OCP (original_ocp)", "boundary condition (NCO_bnd)",
    "conditions (LQNCO) reduce", "see eq:SOP", "the paper's eq. (L):", "Eq. NCO with", "Assumption localProp",
    "eqs. Nstar_stab, Nstar_pstab", "(eq. invarianceEMPC)", "in Section Examples",
])
def test_the_detector_finds_a_planted_label(text):
    assert bare_labels(text), text


@pytest.mark.parametrize("text", [
    "The steady-state problem (SOP, the paper's equation (5)).", "KKT conditions", "the NCO hold",
    "Examples\n--------", "the paper's eq. (8)", "Assumption 3(iii)", "the results", "objective, constraints",
    "stability of the loop", "Table 1: minimal stabilizing horizon", "x_N = x̄ is reachable",
    "lqempc.compare_lq_nl", "the Lagrangian L", "a summary",
])
def test_the_detector_leaves_words_alone(text):
    assert not bare_labels(text), bare_labels(text)


# ---------------------------------------------------------------------------------------------------------
# where a reader sees text


def _modules():
    yield lqempc
    for info in pkgutil.walk_packages(lqempc.__path__, "lqempc."):
        try:
            yield importlib.import_module(info.name)
        except ImportError as exc:  # an optional extra that is not installed
            if "lqempc" in str(exc):
                raise


def _docstrings():
    """``(qualified name, docstring)`` of every module of lqempc and what it defines."""
    seen = set()
    for mod in _modules():
        yield mod.__name__, inspect.getdoc(mod) or ""
        for name, obj in vars(mod).items():
            if getattr(obj, "__module__", None) != mod.__name__ or id(obj) in seen:
                continue
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            seen.add(id(obj))
            yield f"{mod.__name__}.{name}", inspect.getdoc(obj) or ""
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    target = member.fget if isinstance(member, property) else getattr(member, "__func__", member)
                    if inspect.isfunction(target) or isinstance(member, property):
                        yield f"{mod.__name__}.{name}.{attr}", inspect.getdoc(target) or ""


def test_no_docstring_prints_a_paper_label():
    docs = list(_docstrings())
    assert len(docs) > 300  # every module was walked
    bad = [_report(where, bare_labels(doc)) for where, doc in docs if bare_labels(doc)]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("path", sorted((ROOT / "docs" / "tutorials").glob("*.ipynb")), ids=lambda p: p.stem)
def test_no_tutorial_prints_a_paper_label(path):
    nb = nbformat.read(path, as_version=4)
    bad = []
    for i, cell in enumerate(nb.cells):
        texts = [cell.source] + [o.get("text", "") for o in cell.get("outputs", [])]
        for text in texts:
            if bare_labels(text):
                bad.append(_report(f"{path.name} cell {i}", bare_labels(text)))
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("path", [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.rst"))],
                         ids=lambda p: p.name)
def test_no_readme_or_docs_page_prints_a_paper_label(path):
    hits = bare_labels(path.read_text())
    assert not hits, _report(path.name, hits)


def test_no_report_prints_a_paper_label(quick_report):
    from lqempc.report import render_markdown

    out, rep = quick_report
    texts = {"render_markdown(paper=True)": render_markdown(rep, True),
             "render_markdown(paper=False)": render_markdown(rep, False)}
    for f in sorted(out.glob("report.*")):
        # report.html embeds its figures as base64, whose letters are no text (and could spell "DI")
        texts[f.name] = re.sub(r"data:[\w/+.-]+;base64,[A-Za-z0-9+/=\s]+", "data:…", f.read_text())
    assert "report.md" in texts and "report.json" in texts
    bad = [_report(where, bare_labels(t)) for where, t in texts.items() if bare_labels(t)]
    assert not bad, "\n".join(bad)


def test_no_help_text_prints_a_paper_label():
    outputs = {}
    for args in ([], ["reproduce"], ["analyze"], ["steady-state"]):
        r = subprocess.run([sys.executable, "-m", "lqempc.cli", *args, "--help"], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0, r.stderr
        outputs[" ".join(["lqempc", *args, "--help"])] = r.stdout
    r = subprocess.run([sys.executable, "-m", "lqempc.cli", "steady-state"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    outputs["lqempc steady-state"] = r.stdout + r.stderr
    bad = [_report(where, bare_labels(t)) for where, t in outputs.items() if bare_labels(t)]
    assert not bad, "\n".join(bad)


# ---------------------------------------------------------------------------------------------------------
# API summaries: Sphinx's autosummary takes the first sentence, so "(eq. 8)" would end it at "(eq."

_PERIODS = re.compile(r"\.(?:\s+)")
_ABBREVIATIONS = ("et al.", "e.g.", "i.e.", "vs.")  # Sphinx's WELL_KNOWN_ABBREVIATIONS


def autosummary_summary(doc: str) -> str:
    """The summary Sphinx's autosummary shows for ``doc`` (its first sentence), and the paragraph it comes from."""
    para = []
    for line in doc.strip().splitlines():
        if not line.strip():
            break
        para.append(line.strip())
    text = " ".join(para)
    sentences = _PERIODS.split(text)
    if len(sentences) == 1:
        return text
    for i in range(len(sentences)):
        summary = ". ".join(sentences[:i + 1]).rstrip(".") + "."
        if not summary.endswith(_ABBREVIATIONS):
            return summary
    return text


def _api_names():
    """Every name listed under an ``autosummary`` directive of docs/api.rst."""
    names, inside = [], False
    for line in (ROOT / "docs" / "api.rst").read_text().splitlines():
        if line.startswith(".. autosummary::"):
            inside = True
        elif inside and line.strip() and not line.startswith(" "):
            inside = False
        elif inside and line.strip() and not line.strip().startswith(":"):
            names.append(line.strip())
    return names


def _resolve(name: str):
    obj = lqempc
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def test_the_summary_finder_is_sphinxs():
    assert autosummary_summary("Solve the LQ-OCP (eq. lqr_ocp).\n\nMore.") == "Solve the LQ-OCP (eq."
    assert autosummary_summary("Solve it, e.g. fast.") == "Solve it, e.g. fast."
    assert autosummary_summary("The LQ-OCP, the paper's equation (8).") == "The LQ-OCP, the paper's equation (8)."


def test_every_api_summary_is_its_whole_first_paragraph():
    names = _api_names()
    assert len(names) > 50
    cut = []
    for name in names:
        doc = inspect.getdoc(_resolve(name)) or ""
        para = " ".join(line.strip() for line in doc.strip().split("\n\n")[0].splitlines())
        summary = autosummary_summary(doc)
        if summary != para or not para.endswith("."):
            cut.append(f"{name}: autosummary shows {summary!r} of {para!r}")
    assert not cut, "\n".join(cut)
