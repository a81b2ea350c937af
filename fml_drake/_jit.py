"""The compiled kernels: where numba caches them on disk, and a notice while they compile.

Every kernel of the package is ``njit(cache=True)``: numba compiles it on its first call
and writes the machine code to a cache, which later processes load in a fraction of a
second. numba looks for the cache in this order: ``NUMBA_CACHE_DIR`` if set, then the
``__pycache__`` folder beside the module if it is writable. An install whose folder is not
writable (a system or read-only site-packages) would otherwise fall back to numba's own
user-wide folder; this module sends the package's kernels to
``$XDG_CACHE_HOME/fml_drake/numba`` (``~/.cache/fml_drake/numba`` by default) instead, so
they are found, and can be removed, under the package's name. ``NUMBA_CACHE_DIR`` still
wins when set.

While a kernel compiles (a cache miss: the first run after an install or an update), one
line goes to stderr, once per process, so a user knows why the first run is slower.

Every kernel module imports ``njit`` from here, which makes sure this is in place before
any kernel is defined.
"""

from __future__ import annotations

import os
import sys
import tempfile

from numba import njit  # noqa: F401  (re-exported: the kernels' decorator)
from numba.core import config, event

PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))

NOTICE = "fml_drake: compiling the fast-marching kernels for this machine (once; later runs load them from {where})"


def user_cache_dir() -> str:
    """``$XDG_CACHE_HOME/fml_drake/numba`` (``~/.cache`` when XDG_CACHE_HOME is unset or not absolute)."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    if not os.path.isabs(base):
        base = os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "fml_drake", "numba")


def _writable(folder: str) -> bool:
    """Whether a file can be made in ``folder`` (made if missing): numba's own test of a cache folder."""
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def cache_location(package_dir: str = PACKAGE_DIR) -> str:
    """Where the package's kernels are cached: ``NUMBA_CACHE_DIR``, the package's own
    ``__pycache__`` if writable, else :func:`user_cache_dir`."""
    if config.CACHE_DIR:
        return config.CACHE_DIR
    in_tree = os.path.join(package_dir, "__pycache__")
    return in_tree if _writable(in_tree) else user_cache_dir()


def _install_locator() -> None:
    """Put a cache locator for the package's modules first in numba's list, used only when
    ``NUMBA_CACHE_DIR`` is unset and the package folder is not writable."""
    try:
        # lazy: numba's cache internals, only when the package folder cannot be written
        from numba.core import caching

        base = (caching._SourceFileBackedLocatorMixin, caching._CacheLocator)
        impl = caching._CacheImpl
    except AttributeError:  # another numba: its own user-wide folder serves
        return

    class PackageUserCacheLocator(*base):
        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(user_cache_dir(), self.get_suitable_cache_subpath(py_file))

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            if config.CACHE_DIR or not os.path.abspath(py_file).startswith(PACKAGE_DIR + os.sep):
                return None
            if cache_location() != user_cache_dir():
                return None
            return super().from_function(py_func, py_file)

    if not any(c.__name__ == PackageUserCacheLocator.__name__ for c in impl._locator_classes):
        impl._locator_classes = [PackageUserCacheLocator] + list(impl._locator_classes)


class _CompileNotice(event.Listener):
    """Prints :data:`NOTICE` once per process when a kernel of the package starts compiling."""

    def __init__(self):
        self.printed = False

    def on_start(self, ev):
        if self.printed:
            return
        dispatcher = (ev.data or {}).get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        if module == "fml_drake" or module.startswith("fml_drake."):
            self.printed = True
            print(NOTICE.format(where=cache_location()), file=sys.stderr, flush=True)

    def on_end(self, ev):
        pass


_install_locator()
_notice = _CompileNotice()
event.register("numba:compile", _notice)
