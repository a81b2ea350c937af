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
    assert learner.auto_learn(learner.plan([0.38, 0.28, 0.02])).auto_learned  # auto-learned: the experience now holds two kinds of path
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
        np.testing.assert_array_equal(loaded.plan(start).path, dut.plan(start).path)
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


# -- the configuration, old files, damaged files --------------------------------------------
import dataclasses
import io
import json
import os
import stat
import struct
import threading
from pathlib import Path


DATA = Path(__file__).parent / "data"


def test_save_then_load_round_trips_every_configuration_field(tmp_path):
    from fml_drake import FmlConfig

    grid = Grid((0, 0), (0.4, 0.3), 0.01)
    config = FmlConfig(sat=0.15, aoi=3.0, kappa_threshold=0.55, auto_learning=False, obstacle_aoi=2.5, step=0.3,
                       depth_scale="max", anisotropy=4.0, tangent_neighbours=5, stencil_radius=2)
    config = config.replace(exact_budget=1234, coarsening=3, region_budget=4321, planner="semi-lagrangian")
    default = FmlConfig()
    for f in dataclasses.fields(FmlConfig):
        assert getattr(config, f.name) != getattr(default, f.name), f"{f.name} must differ from its default"
    dut = FastMarchingLearner(grid, config)
    dut.learn([np.array([[0.05, 0.05], [0.2, 0.25], [0.35, 0.1]])])
    dut.save(tmp_path / "e.npz")
    loaded = FastMarchingLearner.load(tmp_path / "e.npz")
    assert loaded.config == config
    # a default obstacle_aoi (None: follow aoi) stays a default, not the value it resolved to
    FastMarchingLearner(grid, aoi=2).learn(dut.experience.paths).save(tmp_path / "d.npz")
    assert FastMarchingLearner.load(tmp_path / "d.npz").config == FmlConfig(aoi=2)


def test_a_file_of_format_version_1_still_loads():
    from fml_drake import FmlConfig

    # written by the code at commit 7f75c11 (tests/data/write_experience_v1.py)
    dut = FastMarchingLearner.load(DATA / "experience_v1.npz")
    assert dut.config == FmlConfig(sat=0.2, aoi=2.0, kappa_threshold=0.7, auto_learning=True, obstacle_aoi=2.0,
                                   step=0.3, depth_scale="max", anisotropy=4.0, tangent_neighbours=6, stencil_radius=1)
    assert dut.experience.auto_learned == [False, True]
    assert dut.experience.times[0].shape == (40,) and dut.experience.times[1] is None
    with np.load(DATA / "experience_v1_expected.npz") as expected:
        np.testing.assert_array_equal(dut.velocity_map, expected["velocity_map"])
        np.testing.assert_array_equal(dut.tube, expected["tube"])
        np.testing.assert_array_equal(dut.obstacles, expected["obstacles"])
    result = dut.plan([0.03, 0.18])
    np.testing.assert_array_equal(result.path[-1], dut.default_goal)


def _members(file):
    with zipfile.ZipFile(file) as archive:
        return {item.filename: archive.read(item.filename) for item in archive.infolist()}


def _write_members(file, members):
    with zipfile.ZipFile(file, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def _npy(array):
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=True)
    return buffer.getvalue()


def _without(name):
    def damage(good, bad):
        members = _members(good)
        del members[name + ".npy"]
        _write_members(bad, members)
    return damage


def _replaced(name, array):
    def damage(good, bad):
        members = _members(good)
        members[name + ".npy"] = _npy(array)
        _write_members(bad, members)
    return damage


def _params(change):
    def damage(good, bad):
        members = _members(good)
        params = json.loads(str(np.load(io.BytesIO(members["params.npy"]))[()]))
        change(params)
        members["params.npy"] = _npy(np.array(json.dumps(params)))
        _write_members(bad, members)
    return damage


def _bytes(change):
    def damage(good, bad):
        bad.write_bytes(change(bytearray(good.read_bytes())))
    return damage


def _corrupt_deflate(data):
    # scramble the compressed bytes of the largest member
    with zipfile.ZipFile(io.BytesIO(bytes(data))) as archive:
        item = max(archive.infolist(), key=lambda i: i.compress_size)
    start = item.header_offset + 30 + len(item.filename.encode()) + 20
    data[start:start + 40] = bytes(range(40))
    return data


def _zip_version(data):
    # the central directory's "version needed to extract" of every member set to 99.0
    position = 0
    while (position := data.find(b"PK\x01\x02", position)) >= 0:
        data[position + 6:position + 8] = struct.pack("<H", 990)
        position += 4
    return data


def _huge_header(good, bad):
    members = _members(good)
    header = _npy(np.zeros(4, dtype=bool)).replace(b"(4,)", b"(10000000000000,)")
    members["obstacles.npy"] = header
    _write_members(bad, members)


DAMAGE = {
    "truncated": (_bytes(lambda d: d[:200]), "is not a readable fml_drake experience file"),
    "a text file": (lambda good, bad: bad.write_text("hello"), "is not a readable fml_drake experience file"),
    "a foreign archive": (lambda good, bad: np.savez(bad, weights=np.ones(3)), "is not an fml_drake experience file"),
    "corrupt compressed data": (_bytes(_corrupt_deflate), "damaged entry"),
    "an unsupported zip version": (_bytes(_zip_version), "is not a readable .*NotImplementedError"),
    "no format entry": (_without("format"), "is not an fml_drake experience file"),
    "no version entry": (_without("version"), "incomplete .* lacks the entry 'version'"),
    "no params entry": (_without("params"), "incomplete .* lacks the entry 'params'"),
    "no auto_learned entry": (_without("auto_learned"), "incomplete .* lacks the entry 'auto_learned'"),
    "no path": (_without("path_1"), "incomplete .* lacks the entry 'path_1'"),
    "no obstacles entry": (_without("obstacles"), "incomplete .* lacks the entry 'obstacles'"),
    "no teaching obstacles": (_without("teaching_obstacles"), "incomplete .* lacks the entry 'teaching_obstacles'"),
    "a future version": (_replaced("version", np.array(99)), "has format version 99; this build reads versions 1, 2"),
    "a version that is text": (_replaced("version", np.array("two")), "damaged entry 'version'"),
    "params that are not JSON": (_replaced("params", np.array("{not json")), "invalid parameters"),
    "an unknown option": (_params(lambda p: p["config"].update(speed=2)), "unknown learner option.*'speed'"),
    "an invalid option": (_params(lambda p: p["config"].update(sat=7)), "invalid parameters .*sat must lie in"),
    "no grid": (_params(lambda p: p.pop("grid")), "invalid parameters"),
    "a path outside the grid": (_replaced("path_1", np.array([[0.05, 0.15, 0.1], [3.0, 0.1, 0.1]])),
                                "invalid experience .*outside the grid"),
    "a path of another dimension": (_replaced("path_1", np.ones((3, 2)) * 0.1), r"invalid experience .*shape \(n, 3\)"),
    "obstacles of another shape": (_replaced("obstacles", np.zeros((3, 3), bool)), "invalid experience .*grid's shape"),
    "pickled objects": (_replaced("auto_learned", np.array([object(), object()])), "dtype object"),
    "an entry claiming 10^13 elements": (_huge_header, "more than the .* allowed"),
}


def _open_descriptors():
    return len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else 0


@pytest.mark.parametrize("case", list(DAMAGE))
def test_a_damaged_or_foreign_file_gives_a_value_error_naming_it(tmp_path, case):
    good = tmp_path / "good.npz"
    _learner().save(good)
    damage, match = DAMAGE[case]
    bad = tmp_path / "bad.npz"
    damage(good, bad)
    before = _open_descriptors()
    with pytest.raises(ValueError, match=match) as raised:
        FastMarchingLearner.load(bad)
    assert str(bad) in str(raised.value)
    assert _open_descriptors() == before, "load leaked a file handle"


def test_a_missing_file_is_not_a_damaged_one(tmp_path):
    with pytest.raises(FileNotFoundError):
        FastMarchingLearner.load(tmp_path / "absent.npz")


def test_save_removes_the_temporary_files_of_interrupted_saves_and_flushes_the_directory(tmp_path, monkeypatch):
    stale = [tmp_path / ".fml_drake-k1ll3d.npz.tmp", tmp_path / ".fml_drake-x9.npz.tmp"]
    for file in stale:
        file.write_bytes(b"PK\x03\x04 half a zip")
    keep = tmp_path / "notes.tmp"
    keep.write_text("mine")
    flushed = []
    real_fsync = os.fsync

    def fsync(descriptor):
        flushed.append(stat.S_ISDIR(os.fstat(descriptor).st_mode))
        real_fsync(descriptor)

    monkeypatch.setattr(os, "fsync", fsync)
    _learner().save(tmp_path / "e.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.npz", "notes.tmp"]
    assert flushed == [False, True], "the file, then the directory after the rename"
    assert stat.S_IMODE(os.stat(tmp_path / "e.npz").st_mode) == 0o644


def test_load_removes_what_a_killed_save_left_unless_a_save_holds_the_directory(tmp_path):
    import fcntl

    _learner().save(tmp_path / "e.npz")
    stale = tmp_path / ".fml_drake-k1ll3d.npz.tmp"
    stale.write_bytes(b"PK\x03\x04 half a zip")
    descriptor = os.open(tmp_path, os.O_RDONLY)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX)  # as a save in another process holds it
        FastMarchingLearner.load(tmp_path / "e.npz")
        assert stale.exists(), "a load removed a temporary file a running save may own"
    finally:
        os.close(descriptor)
    FastMarchingLearner.load(tmp_path / "e.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.npz"]


def test_concurrent_saves_each_leave_a_whole_file(tmp_path):
    dut = _learner()
    file = tmp_path / "e.npz"
    errors = []

    def save():
        try:
            for _ in range(4):
                dut.save(file)
        except Exception as error:  # pragma: no cover - reported below
            errors.append(error)

    threads = [threading.Thread(target=save) for _ in range(3)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    assert [p.name for p in tmp_path.iterdir()] == ["e.npz"]
    assert len(FastMarchingLearner.load(file).experience) == 2


_SAVER = """
import sys
import numpy as np
from fml_drake import FastMarchingLearner, Grid
grid = Grid((0, 0), (0.2, 0.2), 0.01)
learner = FastMarchingLearner(grid, sat=0.25, aoi=2)
learner.learn([np.array([[0.02, 0.02], [0.18, 0.18]])])
print("ready", flush=True)
n = 0
while True:
    n += 1
    learner.add_path(np.array([[0.02, 0.18], [0.18, 0.02 + 0.001 * (n % 100)]]))
    learner.save(sys.argv[1])
"""


@pytest.mark.slow
def test_saves_killed_at_random_moments_leave_the_old_or_the_new_file_and_no_litter(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    file = tmp_path / "e.npz"
    rng = np.random.default_rng(8)
    for _ in range(8):
        process = subprocess.Popen([sys.executable, "-c", _SAVER, str(file)], stdout=subprocess.PIPE, text=True)
        assert process.stdout.readline().strip() == "ready"
        time.sleep(float(rng.uniform(0.05, 0.6)))
        process.send_signal(signal.SIGKILL)
        process.wait()
        if file.exists():
            assert len(FastMarchingLearner.load(file).experience) >= 2  # whole, old or new
    FastMarchingLearner.load(file).save(file)
    assert [p.name for p in tmp_path.iterdir()] == ["e.npz"]
