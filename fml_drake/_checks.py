"""Argument checks shared by the core's public functions."""

from __future__ import annotations

import numpy as np


def real_array(values, name: str, what: str, copy: bool = False) -> np.ndarray:
    """``values`` as a float array, or ``ValueError`` naming ``name``.

    Strings, bytes and complex numbers are refused; what numpy cannot turn into floats is
    reported as not being ``what`` (for example "an array of quaternions (w, x, y, z)"),
    with numpy's reason.
    """
    if isinstance(values, (str, bytes)) or np.iscomplexobj(values):
        raise ValueError(f"{name} must be an array of real numbers, got {type(values).__name__}")
    try:
        return np.array(values, dtype=float) if copy else np.asarray(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be {what} ({error})") from None
