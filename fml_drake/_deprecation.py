"""Deprecated aliases of public names that moved: they keep working, and say where the name went.

The public API is what ``docs/api.md`` lists. A public name that moves or is renamed keeps an
alias for at least one minor version; the alias warns with a ``DeprecationWarning`` naming the
new place and the version that removes it, and ``CHANGELOG.md`` records the move.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

__all__ = ["install_moved_modules", "moved_names", "warn_deprecated"]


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


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds modules that moved: importing an old name warns and gives the module at its new name."""

    def __init__(self, moves: dict, since: str, removed_in: str):
        self._moves = dict(moves)
        self._since, self._removed_in = since, removed_in

    def find_spec(self, name, path=None, target=None):
        if name not in self._moves:
            return None
        return importlib.util.spec_from_loader(name, self)

    def create_module(self, spec):
        new = self._moves[spec.name]
        # the frame that imports the old name is outside importlib: warn there
        warn_deprecated(f"module {spec.name}", new, since=self._since, removed_in=self._removed_in)
        return importlib.import_module(new)

    def exec_module(self, module):
        # the module is the new one, already executed; the import system files it under the old
        # name too, so both names give one module object (one set of classes)
        pass


def install_moved_modules(moves: dict, *, since: str, removed_in: str) -> None:
    """Let modules that moved be imported at their old names until ``removed_in``.

    Args:
        moves: old module name -> new module name.
        since, removed_in: the versions the move was made in and the alias will be removed in.

    Importing an old name warns (``DeprecationWarning``, naming the new module) and gives the
    new module itself, so ``isinstance`` and ``monkeypatch`` see one module under both names.
    """
    if not any(isinstance(finder, _MovedModules) and finder._moves == moves for finder in sys.meta_path):
        sys.meta_path.append(_MovedModules(moves, since, removed_in))
