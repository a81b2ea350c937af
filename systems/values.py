"""Values the station's systems keep in their Contexts and pass on their abstract ports.

- :class:`Immutable`: the mixin of the frozen dataclasses kept in abstract state (a copy may be
  the value itself).
- :class:`Nothing`, :data:`NO_PLAN`, :data:`NO_VERDICT`, :data:`NO_OCCUPANCY`: what an abstract port carries before it
  has anything to say. Drake's ``Value[object]`` cannot hold ``None`` from Drake 1.52 on
  (``AbstractValue.Make(None)`` raises ``TypeError: object() takes no arguments``), so a port
  that may be empty carries one of these falsy markers instead, on every Drake version alike;
  :func:`present` turns a port's value back into ``value | None``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Immutable", "NO_OCCUPANCY", "NO_PLAN", "NO_VERDICT", "Nothing", "frozen_array", "kept_frozen", "optional_value", "present"]


class Immutable:
    """Mixin for the frozen dataclasses kept in a Context's abstract state.

    Drake copies a system's abstract state (``copy.deepcopy`` for Python values) before every
    unrestricted update, 100 times a second here; these values never change after
    construction (frozen, their arrays read-only), so a copy may be the value itself.
    """

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self


def frozen_array(value, dtype=float) -> np.ndarray:
    """A read-only copy of ``value`` as an array of ``dtype``."""
    array = np.array(value, dtype=dtype)
    array.flags.writeable = False
    return array


def kept_frozen(value, dtype=float) -> np.ndarray:
    """``value`` itself when it is already a read-only array of ``dtype`` owning its data (nothing
    can change it), else :func:`frozen_array` of it: values passed on from one state to the next
    are not copied."""
    if (isinstance(value, np.ndarray) and value.dtype == np.dtype(dtype) and value.flags.owndata
            and not value.flags.writeable):
        return value
    return frozen_array(value, dtype)


@dataclass(frozen=True)
class Nothing(Immutable):
    """The value of an abstract port that has nothing to carry yet (falsy; ``what`` says what is missing)."""

    what: str = "nothing"

    def __bool__(self) -> bool:
        return False


NO_PLAN = Nothing("no plan yet")
"""What the planner's ``plan`` output carries before its first plan."""

NO_VERDICT = Nothing("no verdict yet")
"""What the check's ``check_status`` output carries before its first verdict."""

NO_OCCUPANCY = Nothing("no perceived occupancy yet")
"""What the perceived occupancy's ``occupancy`` output carries before its first frame."""


def present(value):
    """``value`` as read from a port that may be empty: None for a :class:`Nothing`, else the value."""
    return None if isinstance(value, Nothing) else value


def optional_value(value, empty: Nothing):
    """``value`` to put on such a port: ``empty`` in place of None."""
    return empty if value is None else value
