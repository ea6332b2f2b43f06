"""pandas frames of lqempc's result records, built from the records alone (no result class is imported here).

The results' ``to_dataframe()`` methods and :func:`lqempc.interop.to_dataframe` (which picks the builder by the
result's type) call these.  pandas is optional: :func:`pandas` imports it when a frame is asked for.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from ..exceptions import ModelError
from .wording import plural

__all__ = ["pandas", "state_columns", "study_frame", "comparison_frame", "report_frame"]


def pandas():
    try:
        import pandas as pd
    except ImportError as exc:  # pandas is not a dependency of lqempc
        raise ImportError("to_dataframe needs pandas, which is not installed: pip install pandas") from exc
    return pd


def state_columns(n: int, x_names: Optional[Sequence[str]]) -> list[str]:
    """``x0[<name>]`` with the model's state names, ``x0[i]`` without (or with lqempc's default ``x[i]``)."""
    if x_names is None:
        return [f"x0[{i}]" for i in range(n)]
    names = [str(v) for v in x_names]
    if len(names) != n:
        raise ModelError(f"x_names must have {plural(n, 'entry')}, got {len(names)}")
    if names == [f"x[{i}]" for i in range(n)]:
        return [f"x0[{i}]" for i in range(n)]
    return [f"x0[{v}]" for v in names]


def study_frame(pd, hs, x_names):
    X0 = np.atleast_2d(np.asarray(hs.initial_states, float))
    cols = state_columns(X0.shape[1], x_names)
    rows = []
    for (N, idx) in sorted(hs.results):
        r = hs.results[(N, idx)]
        x0 = r.get("x0", X0[idx])
        rows.append({"N": int(N), "idx": int(idx), **{c: float(v) for c, v in zip(cols, x0)},
                     "success": bool(r["success"]), "deviation": float(r["deviation"]),
                     "steps": int(r["steps"]), "status": str(r.get("status", "")),
                     "stopped_early": bool(r.get("stopped_early", False)),
                     "failed_step": r.get("failed_step"), "scheme": str(hs.scheme)})
    columns = ["N", "idx", *cols, "success", "deviation", "steps", "status", "stopped_early", "failed_step",
               "scheme"]
    df = pd.DataFrame(rows, columns=columns)
    df["failed_step"] = df["failed_step"].astype("Int64")
    df.attrs.update({"kind": "HorizonStudy", "scheme": str(hs.scheme), "steps": int(hs.steps),
                     "deviation": "|x_T - x̄| (Euclidean norm, model units)"})
    return df


def comparison_frame(pd, c):
    D = np.atleast_2d(np.asarray(c.directions, float))

    def direction_index(d) -> int:
        dist = np.abs(D - np.asarray(d, float)[None, :]).max(axis=1)
        return int(np.argmin(dist))

    keys = [k for k in ("x", "u", "lam", "mu", "lam_raw") if any(k in s for s in c.samples)]
    rows = {}
    for s in c.samples:
        key = (float(s["radius"]), direction_index(s["direction"]))
        rows[key] = {"radius": key[0], "direction": key[1], "solved": True, "status": "",
                     "active_set_changed": bool(s.get("active_set_changed", False)),
                     **{f"error {k}": float(s[k]) for k in keys},
                     **{f"scaled error {k}": float(s.get(f"scaled_{k}", np.nan)) for k in keys}}
    for f in c.failures:
        key = (float(f["radius"]), direction_index(f["direction"]))
        row = rows.setdefault(key, {"radius": key[0], "direction": key[1], "solved": False, "status": "",
                                    "active_set_changed": False,
                                    **{f"error {k}": np.nan for k in keys},
                                    **{f"scaled error {k}": np.nan for k in keys}})
        row["solved"] = False
        note = f"{f['problem']}: {f['status']}"
        row["status"] = f"{row['status']}; {note}" if row["status"] else note
    columns = ["radius", "direction", *[f"d[{i}]" for i in range(D.shape[1])], "solved", "status",
               "active_set_changed", *[f"error {k}" for k in keys], *[f"scaled error {k}" for k in keys]]
    out = []
    for key in sorted(rows, key=lambda k: (-k[0], k[1])):
        row = rows[key]
        out.append({**row, **{f"d[{i}]": float(v) for i, v in enumerate(D[key[1]])}})
    df = pd.DataFrame(out, columns=columns)
    df.attrs.update({"kind": "LQComparison", "scheme": str(c.scheme), "N": int(c.N), "outcome": c.outcome,
                     "error": "max-norm LQ vs nonlinear error over the trajectory, model units",
                     "scaled error": "the same in units-free coordinates (lqempc.model.scaling)",
                     "direction": "row of LQComparison.directions (scaled coordinates)"})
    return df


def report_frame(pd, rep):
    rows = [{"name": name, "assumption": chk.assumption, "holds": chk.holds, "detail": chk.detail}
            for name, chk in rep.items()]
    df = pd.DataFrame(rows, columns=["name", "assumption", "holds", "detail"])
    df["holds"] = df["holds"].astype("boolean")  # None (inconclusive) stays <NA>
    df.attrs.update({"kind": "AssumptionReport", "model": getattr(rep, "model", ""), "N": getattr(rep, "N", 0)})
    return df
