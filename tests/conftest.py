import os

# Figures are written headless; nothing opens a window.
os.environ.setdefault("MPLBACKEND", "Agg")
# rerun: no analytics from test runs.
os.environ.setdefault("RERUN_ANALYTICS", "false")
