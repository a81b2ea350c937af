"""The learner's configuration: one frozen, validated record of every parameter.

:class:`FmlConfig` is what :class:`fml_drake.FastMarchingLearner` is built from, what
:meth:`~fml_drake.FastMarchingLearner.save` writes and what
:meth:`~fml_drake.FastMarchingLearner.load` reads back, so each parameter is written
once and checked where it enters: a value that cannot be served is refused when the
configuration is made, with the limit in the message, not later inside ``plan``.

Units: ``aoi``, ``obstacle_aoi`` and ``step`` are in cells of the learner's grid; ``sat``
and ``kappa_threshold`` are speeds relative to the fastest (F in [0, 1]).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

MIN_SAT = 1e-9
"""Smallest ``sat``: below it the slow speed's square (the direction-aware metric holds
1 / sat²) and the arrival times lose their meaning in float64."""

MAX_AOI = 1e6
"""Largest ``aoi`` and ``obstacle_aoi`` in cells (a tube wider than any grid the core serves)."""

MIN_STEP = 0.01
"""Smallest descent step in cells: a path of 100 cells is then 10,000 points."""

MAX_TANGENT_NEIGHBOURS = 256
"""Largest ``tangent_neighbours`` (samples averaged into each tube cell's direction)."""

MAX_ANISOTROPY = {1: 30.0, 2: 75.0, 3: 90.0}
"""Largest ``anisotropy`` per ``stencil_radius``. The direction-aware solver is a
label-correcting march whose re-visits grow steeply with the anisotropy on a given
stencil (measured on a 30 x 30 scene with two demonstrations, sat 0.25, aoi 5, the worst
of the scenes tried: about 100 updates per cell at these limits, 190-360 just above them,
10,000 at a = 100 on the 8-neighbour stencil). A wider stencil serves stronger anisotropy."""

DEPTH_SCALES = ("tube", "max")
PLANNERS = ("auto", "bounded", "semi-lagrangian")
"""The values of ``planner``: each but ``"auto"`` names a :class:`fml_drake.planners.Planner`."""

PLANNING_OPTIONS = ("exact_budget", "region_budget", "coarsening", "step", "planner")
"""The fields that say how plans are made on a map, not what the map is: a learner changes
them in place (:meth:`fml_drake.FastMarchingLearner.set_planning`)."""

MAX_EXACT_BUDGET = 10**8
"""Largest ``exact_budget`` (the most cells a grid of the core may have)."""

MAX_COARSENING = 64
"""Largest ``coarsening`` (edge of a coarse block in cells)."""


def _real(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def _whole(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a whole number, got {type(value).__name__} {value!r}")
    if not (math.isfinite(float(value)) and float(value).is_integer()):
        raise ValueError(f"{name} must be a whole number, got {value!r}")
    return int(value)


def _within(value, name: str, low, high, *, open_low: bool = False, open_high: bool = False, unit: str = ""):
    """``value`` if it lies in the interval from ``low`` to ``high`` (closed unless said open), else ValueError."""
    inside = (low < value if open_low else low <= value) and (value < high if open_high else value <= high)
    if not inside:
        interval = f"{'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
        raise ValueError(f"{name} must lie in {interval}{' ' + unit if unit else ''}, got {value}")
    return value


def _flag(value, name: str) -> bool:
    if not isinstance(value, (bool, numbers.Integral)) or int(value) not in (0, 1):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__} {value!r}")
    return bool(value)


@dataclass(frozen=True)
class FmlConfig:
    """The parameters of a :class:`~fml_drake.FastMarchingLearner`.

    Args:
        sat: speed of cells without experience, in ``[MIN_SAT, 1)``.
        aoi: radius in cells of the tube around each path, in ``[0, MAX_AOI]``.
        kappa_threshold: a planned path with κ below it is auto-learned.
        auto_learning: whether ``plan`` auto-learns by default.
        obstacle_aoi: area of influence of the obstacles in cells, in ``(0, MAX_AOI]``:
            Eq. 7 slows F within it, from 0 on the obstacle to ``sat`` at this distance.
            None (the default) follows ``aoi``, or 1 when ``aoi`` is 0; see
            :attr:`effective_obstacle_aoi`.
        step: arc-length step of the path descent, in cells, in ``[MIN_STEP, 1]``.
        depth_scale: ``"tube"`` or ``"max"``, how the depth inside the tubes is rescaled
            to [sat, 1] (see :mod:`fml_drake.learning`).
        anisotropy: along/across speed ratio ``a >= 1`` of direction-aware FML, at most
            ``MAX_ANISOTROPY[stencil_radius]``; 1 (the default) is the paper's FML.
        tangent_neighbours: demonstration samples averaged into each tube cell's direction
            (direction-aware FML only), 1 to ``MAX_TANGENT_NEIGHBOURS``.
        stencil_radius: neighbourhood of the direction-aware solver: 1 (8 neighbours in
            2-D, 26 in 3-D, the default), 2 or 3 (16 or 32 neighbours, 2-D only). 1 keeps
            a step from pricing slow cells at a tube's speed in tubes one or two cells wide.
        exact_budget: cells the exact wave from a goal may march (whole, in
            ``[0, MAX_EXACT_BUDGET]``): a query whose estimated cost is within it gets the
            full-march path bit for bit (unless the goal's experience region holds the
            query's corridor: then the region's wave serves it), a costlier one the corridor
            path (within one cell of it, see :mod:`fml_drake.planning`). A budget as large
            as the grid, with ``region_budget`` 0, makes every path exact, at a first-plan
            cost that grows with the query.
        coarsening: edge in cells of the corridor's coarse blocks (whole, in
            ``[1, MAX_COARSENING]``); None (the default) follows the grid's size
            (:func:`fml_drake.planning.default_coarsening`: 5 at 150³, 6 at 1000²).
        region_budget: most cells the experience region's blocks may hold for a goal's
            wave over it to serve starts near the experience (whole, in
            ``[0, MAX_EXACT_BUDGET]``; 0 turns the experience branch off; see
            :mod:`fml_drake.planning`).

    Raises:
        TypeError: a value of the wrong kind (a string for a number, ...).
        ValueError: a value out of its range; the message names the limit.
    """

    sat: float = 0.25
    aoi: float = 5.0
    kappa_threshold: float = 0.6
    auto_learning: bool = True
    obstacle_aoi: float | None = None
    step: float = 0.25
    depth_scale: str = "tube"
    anisotropy: float = 1.0
    tangent_neighbours: int = 8
    stencil_radius: int = 1
    exact_budget: int = 300_000
    coarsening: int | None = None
    region_budget: int = 600_000
    planner: str = "auto"

    def __post_init__(self):
        values = {}
        values["sat"] = _within(_real(self.sat, "sat"), "sat", MIN_SAT, 1.0, open_high=True)
        values["aoi"] = _within(_real(self.aoi, "aoi"), "aoi", 0.0, MAX_AOI, unit="cells")
        values["kappa_threshold"] = _real(self.kappa_threshold, "kappa_threshold")
        values["auto_learning"] = _flag(self.auto_learning, "auto_learning")
        if self.obstacle_aoi is not None:
            values["obstacle_aoi"] = _within(_real(self.obstacle_aoi, "obstacle_aoi"), "obstacle_aoi", 0.0, MAX_AOI,
                                             open_low=True, unit="cells")
        values["step"] = _within(_real(self.step, "step"), "step", MIN_STEP, 1.0, unit="cells")
        if not isinstance(self.depth_scale, str) or self.depth_scale not in DEPTH_SCALES:
            raise ValueError(f"depth_scale must be 'tube' or 'max', got {self.depth_scale!r}")
        radius = _whole(self.stencil_radius, "stencil_radius")
        if radius not in MAX_ANISOTROPY:
            raise ValueError(f"stencil_radius must be 1, 2 or 3, got {radius}")
        values["stencil_radius"] = radius
        anisotropy = _real(self.anisotropy, "anisotropy")
        if anisotropy < 1.0:
            raise ValueError(f"anisotropy must be a number >= 1, got {anisotropy}")
        limit = MAX_ANISOTROPY[radius]
        if anisotropy > limit:
            wider = [f"{MAX_ANISOTROPY[r]:g} with stencil_radius {r}" for r in MAX_ANISOTROPY if r > radius]
            hint = f" ({', '.join(wider)}, 2-D only)" if wider else ""
            raise ValueError(
                f"anisotropy must be at most {limit:g} with stencil_radius {radius}{hint}: beyond it the "
                f"direction-aware solver's work grows steeply; got {anisotropy:g}"
            )
        values["anisotropy"] = anisotropy
        values["tangent_neighbours"] = _within(_whole(self.tangent_neighbours, "tangent_neighbours"),
                                               "tangent_neighbours", 1, MAX_TANGENT_NEIGHBOURS)
        values["exact_budget"] = _within(_whole(self.exact_budget, "exact_budget"), "exact_budget", 0,
                                         MAX_EXACT_BUDGET, unit="cells")
        values["region_budget"] = _within(_whole(self.region_budget, "region_budget"), "region_budget", 0,
                                          MAX_EXACT_BUDGET, unit="cells")
        if self.coarsening is not None:
            values["coarsening"] = _within(_whole(self.coarsening, "coarsening"), "coarsening", 1, MAX_COARSENING,
                                           unit="cells")
        if not isinstance(self.planner, str) or self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {', '.join(map(repr, PLANNERS))}, got {self.planner!r}")
        for name, value in values.items():
            object.__setattr__(self, name, value)

    @property
    def effective_obstacle_aoi(self) -> float:
        """The obstacles' area of influence in cells: ``obstacle_aoi``, else ``aoi``, else 1."""
        if self.obstacle_aoi is not None:
            return self.obstacle_aoi
        return self.aoi if self.aoi > 0 else 1.0

    def check_for(self, ndim: int) -> "FmlConfig":
        """Refuse what a grid of ``ndim`` dimensions cannot serve; returns self."""
        if ndim == 3 and self.stencil_radius != 1:
            raise ValueError(f"in 3-D the stencil is the 26 neighbours (stencil_radius=1), got {self.stencil_radius}")
        if self.anisotropy > 1.0 and ndim not in (2, 3):
            raise ValueError(f"direction-aware FML (anisotropy > 1) works in 2-D and 3-D, not {ndim}-D")
        if self.planner == "bounded" and self.anisotropy > 1.0 and ndim != 3:
            raise ValueError(f"the bounded planner serves direction-aware FML in 3-D only (the Selling scheme); in "
                             f"{ndim}-D use planner='semi-lagrangian' or 'auto'")
        return self

    def planner_for(self, ndim: int) -> str:
        """The planner ``"auto"`` resolves to on a grid of ``ndim`` dimensions (others are themselves)."""
        if self.planner != "auto":
            return self.planner
        if self.anisotropy <= 1.0 or (ndim == 3 and self.aoi >= 2.0):
            return "bounded"
        return "semi-lagrangian"

    def to_dict(self) -> dict:
        """Every field, as JSON-compatible values."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> "FmlConfig":
        """The configuration of :meth:`to_dict`; unknown names are refused."""
        if not isinstance(values, dict):
            raise TypeError(f"a learner configuration must be a dict, got {type(values).__name__}")
        unknown = sorted(set(values) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(f"unknown learner option(s) {', '.join(map(repr, unknown))}; "
                             f"the options are {', '.join(option_names())}")
        return cls(**values)

    def replace(self, **changes) -> "FmlConfig":
        """A copy with some fields changed (validated like a new configuration)."""
        return FmlConfig.from_dict({**self.to_dict(), **changes})


def option_names() -> list[str]:
    return [f.name for f in dataclasses.fields(FmlConfig)]
