"""The LASA per-point figures (fml_drake.bench.per_point): the CONDOR / PUMA formulas."""

import math

import numpy as np
import pytest

pytest.importorskip("similaritymeasures")

from fml_drake import metrics
from fml_drake.bench import per_point as mut
from fml_drake.bench.methods import MethodOutcome, Reproduction


def _demo(n=50):
    t = np.linspace(0.0, 2.0, n)
    return metrics.TimedPath(t, np.stack([np.cos(t), np.sin(t)], axis=1) * 10.0)


def test_a_demonstration_against_itself_scores_zero():
    demo = _demo()
    values = mut.per_point_metrics(demo, demo)
    assert values == {"dtw_per_point_mm": 0.0, "frechet_mm": 0.0, "rmse_time_indexed_mm": 0.0}


def test_a_constant_offset_gives_the_offset_in_every_figure():
    demo = _demo()
    shifted = metrics.TimedPath(demo.times, demo.positions + np.array([3.0, 4.0]))  # 5 mm away everywhere
    values = mut.per_point_metrics(demo, shifted)
    # the identity alignment costs 5 per pair; no warping can be cheaper here for the curve's spacing
    assert values["dtw_per_point_mm"] == pytest.approx(5.0, abs=1e-9)
    assert values["frechet_mm"] == pytest.approx(5.0, abs=1e-9)
    # mean over points and coordinates: sqrt((9 + 16) / 2)
    assert values["rmse_time_indexed_mm"] == pytest.approx(math.sqrt(12.5), rel=1e-12)


def test_rmse_is_time_indexed_and_the_reproduction_rests_at_its_end():
    demo = metrics.TimedPath(np.array([0.0, 1.0, 2.0, 3.0]), np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]))
    # the same line, twice as fast: at t = 0, 1, 2, 3 it is at 0, 2, 3, 3 (held at its end after 1.5 s)
    fast = metrics.TimedPath(np.array([0.0, 1.5]), np.array([[0.0, 0.0], [3.0, 0.0]]))
    sampled = mut.on_demonstration_clock(demo, fast)
    np.testing.assert_allclose(sampled, [[0, 0], [2, 0], [3, 0], [3, 0]])
    values = mut.per_point_metrics(demo, fast)
    assert values["rmse_time_indexed_mm"] == pytest.approx(math.sqrt((0 + 1 + 1 + 0) / 8), rel=1e-12)
    assert values["frechet_mm"] == pytest.approx(1.0, rel=1e-12)


def test_figures_equal_similaritymeasures_on_the_sampled_pair():
    similaritymeasures = pytest.importorskip("similaritymeasures")
    rng = np.random.default_rng(7)
    demo = _demo(40)
    other = metrics.TimedPath(np.sort(rng.uniform(0, 2.5, 60)), rng.normal(size=(60, 2)) * 5)
    sampled = mut.on_demonstration_clock(demo, other)
    values = mut.per_point_metrics(demo, other)
    assert values["dtw_per_point_mm"] == similaritymeasures.dtw(sampled, demo.positions)[0] / 40
    assert values["frechet_mm"] == similaritymeasures.frechet_dist(sampled, demo.positions)
    # the compiled kernels give the library's values bit for bit (the rows after demonstration 0 use them)
    assert mut.per_point_metrics(demo, other, library=False) == values


def test_a_kernel_that_differs_from_the_library_is_caught(monkeypatch):
    demo = _demo(30)
    other = metrics.TimedPath(demo.times, demo.positions[::-1].copy())
    monkeypatch.setattr(metrics, "dtw_distance", lambda a, b: 1.0)
    with pytest.raises(RuntimeError, match="differ from similaritymeasures"):
        mut.per_point_metrics(demo, other)
    assert mut.per_point_metrics(demo, other, library=False)["dtw_per_point_mm"] == 1.0 / 30


def test_dimensions_must_match():
    demo = _demo()
    with pytest.raises(ValueError, match="2-D but the reproduction 3-D"):
        mut.on_demonstration_clock(demo, metrics.TimedPath([0.0, 1.0], np.zeros((2, 3))))


class _Shape:
    def __init__(self, name, demos):
        self.name, self.demonstrations = name, demos


class _Demo:
    def __init__(self, timed):
        self.timed, self.positions = timed, timed.positions


def test_rows_csv_round_trip_and_summary_groups(tmp_path):
    demo = _demo()
    repro = Reproduction(demo.times, demo.positions + 1.0)
    shapes = [_Shape("Angle", [_Demo(demo)] * 2), _Shape("Multi_Models_1", [_Demo(demo)] * 2)]
    rows = []
    for shape in shapes:
        rows += mut.per_point_rows(shape, MethodOutcome("dmp", [repro, repro]))
        rows += mut.per_point_rows(shape, MethodOutcome("promp", [], error="cannot run: missing library"))
    assert [r["status"] for r in rows] == ["ok"] * 2 + ["cannot run: missing library"] * 2 + ["ok"] * 2 + \
        ["cannot run: missing library"] * 2
    mut.write_per_point_csv(tmp_path / "per_point.csv", rows)
    back = mut.read_per_point_csv(tmp_path / "per_point.csv")
    direct = mut.per_point_metrics(demo, metrics.TimedPath(repro.times, repro.positions))
    for key in mut.PER_POINT_METRICS:  # 10 significant digits in the file
        assert [r[key] for r in back[:2]] == pytest.approx([direct[key]] * 2, rel=1e-9)
    assert direct["rmse_time_indexed_mm"] == pytest.approx(1.0, rel=1e-12)  # 1 mm on each coordinate
    assert math.isnan(back[2]["frechet_mm"])
    summary = mut.summarize_per_point(back, ["dmp", "promp"])
    assert "DTW/pt (2 shapes)" in summary and "DTW/pt (1 single)" in summary
    dmp_line = next(line for line in summary.splitlines() if line.startswith("| dmp |"))
    expected = " | ".join(f"{direct[k]:.2f} ± 0.00" for k in mut.PER_POINT_METRICS)
    assert dmp_line == f"| dmp | 4 | {expected} | 2 | {expected} |"
    assert "| promp | 4 | – |" in summary


def test_a_file_with_other_columns_is_refused(tmp_path):
    (tmp_path / "x.csv").write_text("shape,method\nA,b\n")
    with pytest.raises(ValueError, match="per_point.csv columns"):
        mut.read_per_point_csv(tmp_path / "x.csv")


@pytest.mark.slow
def test_a_benchmark_run_writes_per_point_rows_for_every_metrics_row(tmp_path):
    pytest.importorskip("movement_primitives")
    from fml_drake.bench import protocol, report

    result = protocol.run_benchmark(shapes=["Line"], out_dir=tmp_path, methods=["fml-narrow", "dmp"], figures=False,
                                    workers=1, progress=False)
    rows = report.read_metrics_csv(tmp_path / "metrics.csv")
    per_point = mut.read_per_point_csv(tmp_path / "per_point.csv")
    assert [(r["shape"], r["method"], r["demo"]) for r in rows] == \
        [(r["shape"], r["method"], r["demo"]) for r in per_point]
    assert all(r["status"] == "ok" and r["points"] == 1000 for r in per_point)
    assert (tmp_path / "per_point.md").read_text() == result.per_point_summary
