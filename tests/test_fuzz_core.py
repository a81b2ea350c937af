"""A slice of ``benchmarks/fuzz_core.py`` (the full run is 2,000 cases) in the default suite."""

import importlib.util
from pathlib import Path

_SPEC = importlib.util.spec_from_file_location(
    "fuzz_core", Path(__file__).resolve().parents[1] / "benchmarks" / "fuzz_core.py")
fuzz_core = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(fuzz_core)


def test_a_slice_of_the_fuzz_cases_breaks_no_promise():
    report = fuzz_core.run(cases=40, seed=9, workers=0)
    assert report["failures"] == [], fuzz_core.summary_line(report)
    assert set(report["kinds"]) == {"scene", "input", "file"}
