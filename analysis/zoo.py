"""The zoo page: the paper's Table 1 across the literature models (docs/zoo.md).

    python analysis/zoo.py [--quick] [--out DIR] [--models cstr,evaporator,...]

Writes the table (Markdown) to DIR/zoo.md and, with --docs, to docs/zoo.md.
"""

import json
import pathlib
import warnings

import lqempc as lq
from lqempc.core.machine import stamp
from lqempc.study.survey import RHO_II, RHO_III, ModelSurvey, survey, survey_markdown

from _common import parser

HEAD = """# The zoo

lqempc's analyses on economic MPC models from the literature and on constructed hostile ones, one row
per model: the paper's Table 1 across many models.  Every model's source and parameters are in its
docstring (`lqempc.models`).  Built by `python analysis/zoo.py{quick}` ({mode}); the tests in
`tests/test_models_zoo.py` check every model's steady state, margin and verdicts independently.

- **active at x̄**: constraints active at the optimal steady state (rows of `EconomicOCP.g_names()`).
- **dissipative (margin)**: `local_strict_dissipativity` and its margin, in units-free coordinates
  relative to the largest curvature (at most 1); on the critical subspace of the active rows.
- **steady state optimal**: `optimal_steady_state_operation`: "no" with the period and gain of a
  periodic orbit (P = 2..12, stopped at the first one found) cheaper than ℓ(x̄, ū); then the minimal N are not computed, since x̄ is
  not the optimal operating point.  "not proven" where no orbit wins but no certificate is global.
- **LQ-OCP convex**: strictly convex on its equality set at N = {N}, per scheme (exact test).
- **LQ vs NL**: the outcome of `compare_lq_nl` per scheme: exact, second order, not second order or
  not computed (Assumption 3(iii)), with "(solution not unique)" where the LQ-OCP has other optimal points
  and the differences are not approximation errors.
- **minimal N**: from closed loops of {n} initial states: (i) the largest minimal horizon of the
  states that reach x̄ within the largest N tried; (ii) the smallest N from which the eventual
  deviation stays below {rii:g} of the state box; (iii) the same below {riii:g}.  A cell without a number says
  what was tried: "none for N ≤ {Nmax}", and from how many of the states the OCP was infeasible.
  Closed loops run long enough for the slowest mode of the LQ closed loop ({cl}).
"""

EXTRA = {"lq_example": lq.models.lq_example, "indefinite_storage": lq.models.indefinite_storage,
         "active_indefinite": lq.models.active_indefinite, "bound_active": lq.models.bound_active}


def merged(path, models, rows, names):
    """The rows of ``path`` with those computed now in their place (new models appended), and the notes per
    model's command-line name, in the page's order."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        key_of = {models[k]().name: k for k in models}  # a model's name -> its name here
    new = dict(zip((r.name for r in rows), rows))
    out = [new.pop(r["name"], None) or ModelSurvey(**r) for r in json.loads(path.read_text())]
    out += list(new.values())
    return out, {key_of.get(r.name, r.name): r.notes for r in out}


def main():
    p = parser(__doc__)
    p.add_argument("--models", default=None, help="comma-separated names (default: every model)")
    p.add_argument("--docs", action="store_true", help="also write docs/zoo.md")
    p.add_argument("--add", action="store_true",
                   help="keep the other models' rows of DIR/zoo.json and replace or append those computed now")
    a = p.parse_args()
    models = {**{k: v for k, v in lq.models.ZOO.items()}, **EXTRA}
    models["cstr_chain"] = lambda: lq.models.cstr_chain(3)
    models["distillation_column"] = lq.models.distillation_column  # 82 states, composed: sized (see its notes)
    names = a.models.split(",") if a.models else list(models)
    N = 5 if a.quick else 10
    rows, notes = [], {}
    for name in names:
        row = survey(models[name](), N=N, quick=a.quick)
        rows.append(row)
        notes[name] = row.notes
        print(f"{name}: {row.time_s:.1f} s", flush=True)
    if a.add and (pathlib.Path(a.out) / "zoo.json").exists():
        rows, notes = merged(pathlib.Path(a.out) / "zoo.json", models, rows, names)
    n = 2 if a.quick else 4
    text = HEAD.format(quick=" --quick" if a.quick else "", mode="quick settings" if a.quick else "full settings",
                       N=N, n=n, rii=RHO_II, riii=RHO_III, Nmax=8 if a.quick else 12,
                       cl="80 to 160 steps with --quick" if a.quick else "300 to 600 steps")
    command = "python analysis/zoo.py" + (" --quick" if a.quick else "") + (f" --models {a.models}" if a.models else "")
    text += "\n" + stamp(command) + (" Rows of models not named were kept from the earlier run (--add), with their"
                                     " times." if a.add else "") + "\n"
    text += "\n" + survey_markdown(rows) + "\n\nNotes per model:\n\n"
    for name, nt in notes.items():
        text += f"- **{name}**: " + "; ".join(f"{k}: {v}" for k, v in nt.items()) + "\n"
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "zoo.md").write_text(text)
    (out / "zoo.json").write_text(json.dumps([r.to_dict() for r in rows], indent=1))
    if a.docs:
        (pathlib.Path(__file__).resolve().parent.parent / "docs" / "zoo.md").write_text(text)
    print(survey_markdown(rows))


if __name__ == "__main__":
    main()
