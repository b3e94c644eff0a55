"""Names a package re-exports on first use (PEP 562), so importing the package imports nothing heavy.

Why: ``import htd_refine``, ``htd_refine.pipeline`` and ``htd_refine.body`` must not load torch (the CLI's
start-up, ``export`` without torch), yet each offers names from modules that do. One implementation of the
module-level ``__getattr__`` / ``__dir__`` pair serves all three.
"""
from __future__ import annotations

import importlib
from typing import Any, Callable, Dict, Iterable, Tuple


def lazy_names(package: str, names: Dict[str, str], namespace: Dict[str, Any],
               listed: Iterable[str] = ()) -> Tuple[Callable[[str], Any], Callable[[], list]]:
    """The ``(__getattr__, __dir__)`` pair of ``package`` resolving ``names`` (public name -> module path
    relative to ``package``) on first access; each value is cached in ``namespace`` (the package's
    ``globals()``) so the hook runs once per name. ``listed``: extra names ``dir()`` shows (``__all__``)."""
    listed = tuple(listed)

    def __getattr__(name: str) -> Any:
        mod = names.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{mod}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list:
        return sorted(set(namespace) | set(listed))

    return __getattr__, __dir__
