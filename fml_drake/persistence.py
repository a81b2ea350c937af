"""The experience file: a learner's configuration, grid, experience and obstacles in one ``.npz``.

:func:`save_learner` and :func:`load_learner` are what
:meth:`fml_drake.FastMarchingLearner.save` and :meth:`~fml_drake.FastMarchingLearner.load`
call. A save is written next to its destination and moved into place in one step, so an
interrupted save leaves any previous file intact; loading cleans the temporaries killed saves
left beside the file.

Format (numpy ``.npz``), version 2: ``format`` = "fml_drake.experience", ``version`` = 2,
``params`` (JSON: ``{"grid": {lower, upper, resolution}, "config": every field of FmlConfig}``),
``auto_learned`` (bool, one per path), ``path_<i>`` ((n_i, d) float, world units), ``times_<i>``
((n_i,) seconds, only where known), ``teaching_obstacles`` and ``obstacles`` (bool, grid shape).
Version 1 (read too) kept the configuration's fields flat beside ``grid``. Version 3 is version 2
with ``orientations_<i>`` ((n_i, 4) unit quaternions w, x, y, z, only where recorded); a learner
without orientations still writes version 2. A configuration field a file does not name takes its
default (files written before the field existed).
"""

from __future__ import annotations

import json
import os

import numpy as np

from fml_drake._files import ArchiveReader, remove_stale_temporaries_beside, write_atomically
from fml_drake.config import FmlConfig
from fml_drake.grid import Grid

__all__ = ["FILE_FORMAT", "FILE_VERSION", "ORIENTATIONS_FILE_VERSION", "READABLE_VERSIONS", "MAX_PATHS",
           "MAX_PATH_POINTS", "save_learner", "load_learner"]

FILE_FORMAT = "fml_drake.experience"
FILE_VERSION = 2
ORIENTATIONS_FILE_VERSION = 3
"""Version of a file whose experience carries orientations (one without is still version 2)."""
READABLE_VERSIONS = (1, 2, 3)
MAX_PATHS = 1_000_000
"""Most paths an experience file may hold."""
MAX_PATH_POINTS = 10_000_000
"""Most points one path of an experience file may hold."""


def save_learner(learner, file) -> None:
    """Write ``learner`` (a :class:`~fml_drake.FastMarchingLearner`) to ``file``.

    Raises:
        TypeError: ``file`` is not a path.
        FileNotFoundError: its directory does not exist.
    """
    file = _path(file)
    experience = learner.experience
    params = {
        "grid": {"lower": learner.grid.lower.tolist(), "upper": learner.grid.upper.tolist(),
                 "resolution": learner.grid.resolution},
        "config": learner.config.to_dict(),
    }
    arrays = {
        "format": np.array(FILE_FORMAT),
        "version": np.array(ORIENTATIONS_FILE_VERSION if learner.carries_orientations else FILE_VERSION),
        "params": np.array(json.dumps(params)),
        "auto_learned": np.array(experience.auto_learned, dtype=bool),
        "teaching_obstacles": learner._teaching_obstacles,
        "obstacles": np.asarray(learner.obstacles),
    }
    for i, (path, times) in enumerate(zip(experience.paths, experience.times)):
        arrays[f"path_{i}"] = path
        if times is not None:
            arrays[f"times_{i}"] = times
    for i, orientations in enumerate(experience.orientations):
        if orientations is not None:
            arrays[f"orientations_{i}"] = orientations
    write_atomically(file, lambda stream: np.savez_compressed(stream, **arrays))


def load_learner(cls, file):
    """The learner of class ``cls`` saved in ``file`` (format version 1, 2 or 3).

    Raises:
        FileNotFoundError, PermissionError: the file cannot be opened.
        ValueError: anything else — the file is damaged, truncated, not an fml_drake experience
            file, of an unknown version, or holds an invalid experience; the message names the
            file and the problem.
    """
    file = _path(file)
    with ArchiveReader(file, "fml_drake experience file") as archive:
        remove_stale_temporaries_beside(file)  # what a killed save left: the file itself is whole
        grid, config = _header(archive, file)
        flags = archive.array("auto_learned", MAX_PATHS, "b")
        if flags.ndim != 1:
            raise archive.error(f"entry 'auto_learned' must be one flag per path, got shape {flags.shape}")
        points = MAX_PATH_POINTS * grid.ndim
        paths = [archive.array(f"path_{i}", points, "fiu") for i in range(len(flags))]
        times = [archive.array(f"times_{i}", MAX_PATH_POINTS, "fiu") if archive.has(f"times_{i}") else None
                 for i in range(len(flags))]
        orientations = [archive.array(f"orientations_{i}", 4 * MAX_PATH_POINTS, "fiu")
                        if archive.has(f"orientations_{i}") else None for i in range(len(flags))]
        teaching = archive.array("teaching_obstacles", grid.size, "b")
        obstacles = archive.array("obstacles", grid.size, "b")
        try:
            learner = cls(grid, config, obstacles=teaching)
            learner._restore(paths, flags.tolist(), times, orientations, obstacles)
        except (ValueError, TypeError) as error:
            raise archive.error(f"holds an invalid experience ({error})") from error
    return learner


def _header(archive, file: str) -> tuple[Grid, FmlConfig]:
    if not archive.has("format") or archive.text("format") != FILE_FORMAT:
        raise archive.error(f"is not an fml_drake experience file (no '{FILE_FORMAT}' header)")
    version = archive.integer("version")
    if version not in READABLE_VERSIONS:
        raise archive.error(f"has format version {version}; this build reads versions "
                            f"{', '.join(map(str, READABLE_VERSIONS))}")
    try:
        return _parse_params(json.loads(archive.text("params")), version)
    except ValueError as error:
        if str(error).startswith(file):
            raise
        raise archive.error(f"holds invalid parameters ({error})") from error
    except (TypeError, KeyError, AttributeError) as error:
        raise archive.error(f"holds invalid parameters ({type(error).__name__}: {error})") from error


def _parse_params(params, version: int) -> tuple[Grid, FmlConfig]:
    if not isinstance(params, dict) or not isinstance(params.get("grid"), dict):
        raise ValueError("the parameters must be a JSON object with a 'grid' entry")
    grid_values = params["grid"]
    unknown = sorted(set(grid_values) - {"lower", "upper", "resolution"})
    if unknown:
        raise ValueError(f"unknown grid entries {unknown}")
    grid = Grid(**grid_values)
    if version == 1:
        values = {key: value for key, value in params.items() if key != "grid"}
    else:
        values = params.get("config")
    return grid, FmlConfig.from_dict(values)


def _path(file) -> str:
    try:
        return os.fsdecode(os.fspath(file))
    except TypeError:
        raise TypeError(f"file must be a path (str, bytes or os.PathLike), got {type(file).__name__}") from None

