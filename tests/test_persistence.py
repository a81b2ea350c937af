import zipfile

import numpy as np
import pytest

from fml_drake import FastMarchingLearner, Grid


def _learner():
    grid = Grid((0, 0, 0), (0.4, 0.3, 0.3), 0.01)
    obstacles = np.zeros(grid.shape, dtype=bool)
    obstacles[18:22, 5:25, 0:20] = True
    t = np.linspace(0, 1, 60)[:, None]
    demo = (1 - t) * np.array([0.05, 0.15, 0.1]) + t * np.array([0.35, 0.15, 0.1]) + np.array([0, 0, 0.15]) * np.sin(np.pi * t)
    learner = FastMarchingLearner(grid, sat=0.25, aoi=3, obstacles=obstacles)
    learner.learn([demo], times=[np.linspace(0, 3, 60)])
    assert learner.plan([0.38, 0.28, 0.02]).auto_learned  # auto-learned: the experience now holds two kinds of path
    dynamic = np.zeros(grid.shape, dtype=bool)
    dynamic[30:33, 0:10, 0:10] = True
    learner.add_obstacles(dynamic)
    return learner


def test_save_then_load_plans_bit_identical_paths(tmp_path):
    dut = _learner()
    assert dut.experience.auto_learned == [False, True]
    file = tmp_path / "experience.npz"
    dut.save(file)
    loaded = FastMarchingLearner.load(file)
    assert loaded.experience.auto_learned == [False, True]
    np.testing.assert_array_equal(loaded.velocity_map, dut.velocity_map)
    np.testing.assert_array_equal(loaded.obstacles, dut.obstacles)
    for start in ([0.05, 0.15, 0.1], [0.2, 0.28, 0.28]):
        np.testing.assert_array_equal(loaded.plan(start, auto_learn=False).path, dut.plan(start, auto_learn=False).path)
    np.testing.assert_array_equal(loaded.experience.times[0], dut.experience.times[0])
    assert loaded.experience.times[1] is None


def test_an_interrupted_save_leaves_the_previous_file_loadable(tmp_path, monkeypatch):
    file = tmp_path / "experience.npz"
    dut = _learner()
    dut.save(file)
    before = file.read_bytes()

    def crash_mid_write(stream, **arrays):
        stream.write(b"PK\x03\x04 half a zip file")
        raise KeyboardInterrupt("power cut")

    monkeypatch.setattr(np, "savez_compressed", crash_mid_write)
    dut.add_path(np.array([[0.05, 0.25, 0.25], [0.35, 0.25, 0.25]]))
    with pytest.raises(KeyboardInterrupt):
        dut.save(file)
    assert file.read_bytes() == before
    assert len(FastMarchingLearner.load(file).experience) == 2
    assert not [p for p in tmp_path.iterdir() if p.name != "experience.npz"], "no temporary file is left behind"


def test_truncated_and_foreign_files_raise_a_clear_error(tmp_path):
    file = tmp_path / "experience.npz"
    _learner().save(file)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(file.read_bytes()[:200])
    with pytest.raises(ValueError, match="not a readable fml_drake experience file"):
        FastMarchingLearner.load(truncated)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.ones(3))
    with pytest.raises(ValueError, match="not an fml_drake experience file"):
        FastMarchingLearner.load(foreign)
    text = tmp_path / "notes.npz"
    text.write_text("hello")
    with pytest.raises(ValueError, match="not a readable"):
        FastMarchingLearner.load(text)
    # a well-formed archive with a member missing
    broken = tmp_path / "broken.npz"
    with zipfile.ZipFile(file) as source, zipfile.ZipFile(broken, "w") as target:
        for item in source.infolist():
            if item.filename != "path_0.npy":
                target.writestr(item, source.read(item.filename))
    with pytest.raises(ValueError, match="incomplete"):
        FastMarchingLearner.load(broken)
