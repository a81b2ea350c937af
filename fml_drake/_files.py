"""Files the core writes and reads: crash-safe saves, and a reader that trusts nothing.

:func:`write_atomically` writes next to the destination and renames into place, so an
interrupted save leaves the previous file whole. While it works it holds an exclusive
lock on the directory (``flock``, where the platform has it), so every temporary file
it finds there belongs to an earlier save that was killed, and it removes them (a load
does too, when no save holds the directory); after the rename it flushes the directory,
so the new name survives a power cut.

:class:`ArchiveReader` reads a numpy ``.npz`` archive member by member, checks each
array's header (kind and size, against a cap the caller gives) before allocating it,
and turns every way a damaged or foreign file can fail into ``ValueError`` naming the
file and the problem. The file is closed on every path out.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import zipfile

import numpy as np

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows: no directory lock, no clean-up
    fcntl = None

TEMPORARY_PREFIX = ".fml_drake-"
TEMPORARY_SUFFIX = ".npz.tmp"


@contextlib.contextmanager
def _directory_lock(directory: str, *, wait: bool = True):
    """An exclusive lock on ``directory``; yields its descriptor, or None where locks are unavailable
    (or, with ``wait=False``, when another process holds it)."""
    if fcntl is None:
        yield None
        return
    try:
        descriptor = os.open(directory, os.O_RDONLY)
    except OSError:
        yield None
        return
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield None
            return
        yield descriptor
    finally:
        os.close(descriptor)  # closing releases the lock


def _remove_stale_temporaries(directory: str) -> list[str]:
    """Delete the temporary files of earlier saves that never finished (call under the lock)."""
    removed = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(directory):
            if entry.name.startswith(TEMPORARY_PREFIX) and entry.name.endswith(TEMPORARY_SUFFIX):
                with contextlib.suppress(FileNotFoundError, IsADirectoryError, PermissionError):
                    os.unlink(entry.path)
                    removed.append(entry.name)
    return removed


def remove_stale_temporaries_beside(file: str) -> list[str]:
    """Delete the temporary files that killed saves left beside ``file`` (as a load does), unless a
    save holds the directory right now; the names removed. Never raises."""
    directory = os.path.dirname(os.path.abspath(file))
    with _directory_lock(directory, wait=False) as descriptor:
        return _remove_stale_temporaries(directory) if descriptor is not None else []


def write_atomically(file: str, write) -> None:
    """Write ``file`` with ``write(stream)`` so that it is always either the old or the new file.

    Args:
        file: destination path (str).
        write: callable taking a binary stream.

    Raises:
        FileNotFoundError: the destination's directory does not exist.
        OSError: the directory cannot be written (the message names it).
    """
    directory = os.path.dirname(os.path.abspath(file))
    if not os.path.isdir(directory):
        raise FileNotFoundError(f"cannot save {file}: the directory {directory} does not exist")
    with _directory_lock(directory) as descriptor:
        if descriptor is not None:
            _remove_stale_temporaries(directory)
        try:
            handle, temporary = tempfile.mkstemp(prefix=TEMPORARY_PREFIX, suffix=TEMPORARY_SUFFIX, dir=directory)
        except OSError as error:
            raise type(error)(error.errno, f"cannot save {file}: cannot write in {directory} ({error.strerror})") from error
        try:
            # mkstemp makes the file private (0600); keep the mode of the file it replaces
            with contextlib.suppress(OSError):
                os.fchmod(handle, os.stat(file).st_mode & 0o7777 if os.path.exists(file) else 0o644)
            with os.fdopen(handle, "wb") as stream:
                write(stream)
                stream.flush()
                os.fsync(stream.fileno())
            os.replace(temporary, file)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(temporary)
            raise
        if descriptor is not None:
            with contextlib.suppress(OSError):  # some file systems cannot flush a directory
                os.fsync(descriptor)


class ArchiveReader:
    """Members of a ``.npz`` archive, read defensively (use as a context manager).

    Args:
        file: path (str). Opening it may raise ``OSError`` (missing file, no permission);
            everything that goes wrong after that raises ``ValueError`` naming the file.
        what: what the file should be, for the messages.
    """

    def __init__(self, file: str, what: str = ".npz archive"):
        self.file = file
        self.what = what
        self._stream = open(file, "rb")
        try:
            self._archive = zipfile.ZipFile(self._stream)
            self._members = set(self._archive.namelist())
        except BaseException as error:
            self._stream.close()
            if isinstance(error, Exception):
                raise self.error(f"is not a readable {self.what} ({type(error).__name__}: {error})") from error
            raise

    def __enter__(self) -> "ArchiveReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        try:
            self._archive.close()
        finally:
            self._stream.close()

    def error(self, problem: str) -> ValueError:
        return ValueError(f"{self.file} {problem}")

    def has(self, name: str) -> bool:
        return name + ".npy" in self._members

    def array(self, name: str, max_elements: int, kinds: str) -> np.ndarray:
        """The array stored as ``name``, if its dtype kind is one of ``kinds`` and it holds
        at most ``max_elements`` elements (checked before reading its data)."""
        member = name + ".npy"
        if member not in self._members:
            raise self.error(f"is an incomplete {self.what}: it lacks the entry {name!r}")
        try:
            with self._archive.open(member) as stream:
                version = np.lib.format.read_magic(stream)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(stream)
                else:
                    shape, _, dtype = np.lib.format.read_array_header_2_0(stream)
            if dtype.hasobject or dtype.kind not in kinds:
                raise ValueError(f"holds dtype {dtype}, expected kind {'/'.join(kinds)}")
            elements = int(np.prod(shape, dtype=object))
            if elements > max_elements:
                raise ValueError(f"holds {elements} elements, more than the {max_elements} allowed")
            with self._archive.open(member) as stream:
                return np.lib.format.read_array(stream, allow_pickle=False)
        except Exception as error:
            raise self.error(f"has a damaged entry {name!r} ({type(error).__name__}: {error})") from error

    def text(self, name: str, max_chars: int = 1 << 20) -> str:
        value = self.array(name, 1, "U")
        if value.shape != ():
            raise self.error(f"entry {name!r} must hold one string, got shape {value.shape}")
        text = str(value[()])
        if len(text) > max_chars:
            raise self.error(f"entry {name!r} is longer than {max_chars} characters")
        return text

    def integer(self, name: str) -> int:
        value = self.array(name, 1, "iu")
        if value.shape != ():
            raise self.error(f"entry {name!r} must hold one integer, got shape {value.shape}")
        return int(value[()])
