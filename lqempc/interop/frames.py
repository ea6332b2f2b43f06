"""lqempc results as pandas DataFrames: one row per sample or per check.

:func:`to_dataframe` takes a :class:`lqempc.HorizonStudy` (one row per
``(N, initial state)``), a :class:`lqempc.LQComparison` (one row per
``(radius, direction)``) or an :class:`lqempc.AssumptionReport` (one row per
check).  pandas is optional: it is imported when the function is called.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

from ..core.frames import comparison_frame, pandas, report_frame, study_frame
from ..exceptions import ModelError

__all__ = ["to_dataframe"]


def to_dataframe(obj: Any, *, x_names: Optional[Sequence[str]] = None):
    """A ``pandas.DataFrame`` of a sweep, an LQ comparison or an assumption report.

    Parameters
    ----------
    obj : HorizonStudy or LQComparison or AssumptionReport
    x_names : sequence of str, optional
        State names for a :class:`~lqempc.HorizonStudy`'s initial-state
        columns (``prob.x_names``); without them the columns are ``x0[i]``.

    Returns
    -------
    pandas.DataFrame
        - ``HorizonStudy``: one row per ``(N, sample)``: ``N``, ``idx``, the
          initial state (``x0[<name>]`` or ``x0[i]``), ``success``,
          ``deviation`` (``|x̂_T - x̄|``, Euclidean, model units), ``steps``,
          ``status``, ``stopped_early``, ``failed_step``, ``scheme``.
        - ``LQComparison``: one row per ``(radius, direction)`` that was
          solved or failed: ``radius``, ``direction`` (row of
          ``directions``) and its entries ``d[i]``, ``solved``, ``status``
          (of a failed solve), ``active_set_changed``, ``error x`` …
          ``error mu`` (model units) and ``scaled error x`` … (units-free,
          the ones the verdicts use).
        - ``AssumptionReport``: one row per check: ``name``, ``assumption``
          (the paper's label), ``holds`` (``<NA>`` when inconclusive), ``detail``.

        ``DataFrame.attrs`` keeps the scheme, horizon or model and the
        meaning of the numeric columns.

    Raises
    ------
    ImportError
        Without pandas (``pip install pandas``).
    ModelError
        For any other object.

    Examples
    --------
    >>> import pytest
    >>> pd = pytest.importorskip("pandas")
    >>> import lqempc as lq
    >>> from lqempc.interop import to_dataframe
    >>> prob = lq.models.cstr()
    >>> df = to_dataframe(lq.check_assumptions(prob, N=5, compare=False))
    >>> df.loc[df.name == "controllable", ["assumption", "holds"]].to_numpy().tolist()
    [['2(ii)', False]]
    >>> hs = lq.stabilizing_horizon(prob, "ii", [[0.3, 0.7]], [1, 4], serial=True, quiet=True)
    >>> to_dataframe(hs, x_names=prob.x_names)[["N", "x0[x_A]", "x0[x_B]", "success"]]
       N  x0[x_A]  x0[x_B]  success
    0  1      0.3      0.7     True
    1  4      0.3      0.7     True
    """
    from ..analysis.assumptions import AssumptionReport
    from ..analysis.compare import LQComparison
    from ..loops.sweep import HorizonStudy

    if isinstance(obj, HorizonStudy):
        return study_frame(pandas(), obj, x_names)
    if isinstance(obj, LQComparison):
        return comparison_frame(pandas(), obj)
    if isinstance(obj, AssumptionReport):
        return report_frame(pandas(), obj)
    raise ModelError(f"to_dataframe takes a HorizonStudy, an LQComparison or an AssumptionReport, "
                     f"got {type(obj).__name__}")
