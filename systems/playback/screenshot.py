"""Screenshots of the HTML playback files in headless Chromium, and how much of the frame the scene fills.

:func:`screenshot` renders a page with Debian's ``chromium`` (software WebGL, a fresh profile each
time) at 1400 x 900; :func:`measure` reads the PNG back and reports, with the page's own overlays
(the legend box and meshcat's "Open Controls" bar) left out:

- ``bbox_fraction``: the share of the frame covered by the bounding box of the pixels that are
  not the white background (the scene's extent on screen);
- ``fill_fraction``: the share of the frame's pixels that are not background;
- ``marks``: for each mark of :data:`fml_drake.style.COLOURS` looked for, how many pixels have
  its hue (and enough saturation): the start, goal, planned path and demonstrations on screen;
- ``arm_fraction``: the share of the frame's pixels drawn in the default arm's colours as lit (its grey
  body and its steel-blue joint caps), and ``arm_caps``: how many pixels have the caps' colour.

``python -m fml_drake.systems.playback.screenshot FILE.html ...`` prints these for each file and writes
``FILE.png`` beside it.
"""

from __future__ import annotations

import colorsys
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

import numpy as np

from fml_drake.style import COLOURS

__all__ = ["CHROMIUM_FLAGS", "WINDOW", "chromium", "measure", "screenshot"]

WINDOW = (1400, 900)
# --run-all-compositor-stages-before-draw: without it Chromium 156's virtual time stalled on
# these WebGL pages (7 of 13 runs never ended; with it 17 of 17 took 7-27 s)
CHROMIUM_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                  "--enable-unsafe-swiftshader", "--hide-scrollbars", "--run-all-compositor-stages-before-draw")
# first 15 s of virtual time (the animation played through, the arm at the goal); should that not
# finish within 120 s of real time, a picture of the page as loaded (the animation's first frame)
WAITS = (("--virtual-time-budget=15000", 120.0), ("--timeout=20000", 120.0))
# pixels of the page's overlays, (x0, y0, x1, y1): the legend (top left) and meshcat's controls bar
OVERLAYS = ((0, 0, 330, 200), (1120, 0, 1400, 24))
BACKGROUND_LEVEL = 245  # a pixel with every channel at or above this is background (white)
# hue half-width (degrees) and least saturation a pixel needs to count as a mark's colour
MARK_TOLERANCE = {"start": (8.0, 0.8), "goal": (12.0, 0.6), "planned": (12.0, 0.35),
                  "demonstrations": (12.0, 0.25), "executed": (8.0, 0.5), "rejected": (8.0, 0.6)}
# the default arm's colours as lit in the page: a grey body (saturation below ARM_GREY_SATURATION, value
# within ARM_GREY_VALUES) and steel-blue caps (hue within 15 deg of ARM_CAP_HUE, saturation
# within ARM_CAP_SATURATION)
ARM_GREY_SATURATION, ARM_GREY_VALUES = 0.08, (0.12, 0.88)
ARM_CAP_HUE, ARM_CAP_SATURATION = 201.0, (0.08, 0.35)


def chromium() -> str | None:
    """The Chromium executable (``chromium``, ``chromium-browser``), or None."""
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot(html, png=None) -> pathlib.Path:
    """Render ``html`` in headless Chromium at :data:`WINDOW` and write ``png`` (default: beside it),
    waiting as :data:`WAITS` says.

    Raises:
        FileNotFoundError: no Chromium, or no such page. RuntimeError: Chromium wrote no picture.
    """
    html = pathlib.Path(html).resolve()
    if not html.is_file():
        raise FileNotFoundError(f"no such page: {html}")
    executable = chromium()
    if executable is None:
        raise FileNotFoundError("chromium is not installed (Debian: apt-get install chromium)")
    png = html.with_suffix(".png") if png is None else pathlib.Path(png).resolve()
    png.unlink(missing_ok=True)
    notes = []
    for wait, timeout in WAITS:
        with tempfile.TemporaryDirectory(prefix="fml-chromium-") as profile:  # a fresh profile: no stale lock
            command = [executable, *CHROMIUM_FLAGS, wait, f"--window-size={WINDOW[0]},{WINDOW[1]}",
                       f"--user-data-dir={profile}", f"--screenshot={png}", html.as_uri()]
            try:
                result = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
                notes.append(f"{wait}: exit {result.returncode}, {result.stderr[-1000:]}")
            except subprocess.TimeoutExpired:
                notes.append(f"{wait}: no picture within {timeout:g} s")
        if png.is_file():
            return png
    raise RuntimeError(f"chromium wrote no screenshot of {html}: " + "; ".join(notes))


def _hues(rgb: np.ndarray):
    """Hue (degrees), saturation and value of (n, 3) uint8 pixels."""
    values = rgb.astype(float) / 255.0
    top, bottom = values.max(axis=1), values.min(axis=1)
    span = np.where(top > bottom, top - bottom, 1.0)
    r, g, b = values.T
    hue = np.where(top == r, (g - b) / span % 6, np.where(top == g, (b - r) / span + 2, (r - g) / span + 4)) * 60.0
    saturation = np.where(top > 0, (top - bottom) / np.where(top > 0, top, 1.0), 0.0)
    return np.where(top > bottom, hue, 0.0), saturation, top


def measure(png, marks=("start", "goal", "planned", "demonstrations")) -> dict:
    """What a screenshot shows (see the module docstring); fractions in [0, 1], marks in pixels."""
    from matplotlib import image  # lazy: matplotlib is heavy; only measuring a screenshot needs its PNG reader

    picture = image.imread(str(png))
    rgb = np.asarray(picture[..., :3] * 255 if picture.dtype != np.uint8 else picture[..., :3]).round().astype(np.uint8)
    height, width = rgb.shape[:2]
    keep = np.ones((height, width), dtype=bool)
    for x0, y0, x1, y1 in OVERLAYS:
        keep[y0:y1, x0:x1] = False
    scene = keep & np.any(rgb < BACKGROUND_LEVEL, axis=2)
    rows, columns = np.nonzero(scene)
    bbox = 0.0 if len(rows) == 0 else (rows.max() - rows.min() + 1) * (columns.max() - columns.min() + 1) / (height * width)
    hue, saturation, value = _hues(rgb[keep])
    found = {}
    for key in marks:
        h, s, _ = colorsys.rgb_to_hsv(*(c / 255.0 for c in COLOURS[key]))
        half_width, least = MARK_TOLERANCE[key]
        distance = np.abs((hue - h * 360.0 + 180.0) % 360.0 - 180.0)
        found[key] = int(np.count_nonzero((distance <= half_width) & (saturation >= min(least, s * 0.8)) & (value >= 0.2)))
    grey = (saturation < ARM_GREY_SATURATION) & (value > ARM_GREY_VALUES[0]) & (value < ARM_GREY_VALUES[1])
    caps = ((np.abs((hue - ARM_CAP_HUE + 180.0) % 360.0 - 180.0) <= 15.0) & (saturation >= ARM_CAP_SATURATION[0])
            & (saturation <= ARM_CAP_SATURATION[1]) & (value >= 0.35))
    return {"png": str(png), "size": [width, height], "bbox_fraction": float(bbox),
            "fill_fraction": float(np.count_nonzero(scene) / keep.sum()), "marks": found,
            "arm_fraction": float(np.count_nonzero(grey | caps) / keep.sum()), "arm_caps": int(np.count_nonzero(caps))}


def main(argv=None) -> int:
    pages = list(sys.argv[1:] if argv is None else argv)
    if not pages:
        print("usage: python -m fml_drake.systems.playback.screenshot FILE.html [FILE.html ...]", file=sys.stderr)
        return 2
    status = 0
    for page in pages:
        try:
            result = measure(screenshot(page))
        except (FileNotFoundError, RuntimeError) as error:
            print(f"{page}: {error}", file=sys.stderr)
            status = 2
            continue
        marks = ", ".join(f"{k} {v} px" for k, v in result["marks"].items())
        print(f"{page}: scene bounding box {100 * result['bbox_fraction']:.1f} % of the frame, non-background "
              f"pixels {100 * result['fill_fraction']:.1f} %; {marks}; {result['png']}")
    return status


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
