"""Deprecated aliases of public names that moved: they keep working, and say where the name went.

The public API is what ``docs/api.md`` lists. A public name that moves or is renamed keeps an
alias for at least one minor version; the alias warns with a ``DeprecationWarning`` naming the
new place and the version that removes it, and ``CHANGELOG.md`` records the move.
"""

from __future__ import annotations

import importlib
import warnings

__all__ = ["moved_names", "warn_deprecated"]


def warn_deprecated(old: str, new: str, *, since: str, removed_in: str, stacklevel: int = 3) -> None:
    """Warn that ``old`` is deprecated in favour of ``new``."""
    warnings.warn(f"{old} is deprecated since fml_drake {since} and will be removed in {removed_in}: use {new}",
                  DeprecationWarning, stacklevel=stacklevel)


def moved_names(module: str, moves: dict, *, since: str, removed_in: str, gone: dict | None = None):
    """A module ``__getattr__`` serving names that moved to other modules.

    Args:
        module: the old module's name (``__name__``).
        moves: old name -> ``"package.module"`` or ``"package.module:new_name"`` where it lives now.
        since, removed_in: the versions the alias was added in and will be removed in.
        gone: old name -> what to use instead, for names with no one-to-one replacement
            (importing one raises an ``ImportError`` that says so: ``from m import name`` would turn
            an ``AttributeError`` into a message that does not).
    """
    gone = dict(gone or {})

    def __getattr__(name: str):
        if name in moves:
            target_module, _, target_name = moves[name].partition(":")
            target_name = target_name or name
            warn_deprecated(f"{module}.{name}", f"{target_module}.{target_name}", since=since, removed_in=removed_in)
            return getattr(importlib.import_module(target_module), target_name)
        if name in gone:
            raise ImportError(f"{module}.{name} was removed in fml_drake {since}: {gone[name]}", name=module)
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__
