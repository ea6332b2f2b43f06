"""Write the public signatures of an lqempc checkout as JSON: ``python public_signatures.py > out.json``.

Run with that checkout first on ``PYTHONPATH``.  ``tests/data/signatures_2cfbe85.json`` was written from the
release before issue 19 (``git worktree add /tmp/old 2cfbe85``; ``PYTHONPATH=/tmp/old python
tests/data/public_signatures.py``); ``tests/test_api_compat.py`` checks that every parameter of it still works.
"""

import inspect
import json
import sys

import lqempc as lq


def params(fn) -> list:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return []
    return [{"name": p.name, "kind": p.kind.name, "default": p.default is not inspect.Parameter.empty}
            for p in sig.parameters.values()]


def walk() -> dict:
    out = {}
    for name in sorted(lq.__all__):
        obj = getattr(lq, name)
        if inspect.isclass(obj):
            if obj.__init__ is not object.__init__ and "__init__" in vars(obj):
                out[f"{name}.__init__"] = params(obj.__init__)
            for m, f in sorted(vars(obj).items()):
                if not m.startswith("_") and inspect.isfunction(f):
                    out[f"{name}.{m}"] = params(f)
        elif inspect.isfunction(obj):
            out[name] = params(obj)
    return out


if __name__ == "__main__":
    json.dump(walk(), sys.stdout, indent=1, sort_keys=True)
