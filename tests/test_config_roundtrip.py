"""Any valid configuration survives to_dict/from_dict and a learner's save/load, field for field."""

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fml_drake import FastMarchingLearner, FmlConfig, Grid
from fml_drake.config import MAX_ANISOTROPY


@st.composite
def configurations(draw):
    radius = draw(st.sampled_from(sorted(MAX_ANISOTROPY)))
    return FmlConfig(
        sat=draw(st.floats(0.01, 0.9)),
        aoi=draw(st.sampled_from([0.0, 1.0, 2.5, 4.0])),
        kappa_threshold=draw(st.floats(0.0, 1.0)),
        auto_learning=draw(st.booleans()),
        obstacle_aoi=draw(st.one_of(st.none(), st.floats(0.5, 6.0))),
        step=draw(st.floats(0.05, 1.0)),
        depth_scale=draw(st.sampled_from(["tube", "max"])),
        anisotropy=draw(st.sampled_from([1.0, 3.0, 12.5])),
        tangent_neighbours=draw(st.integers(1, 12)),
        stencil_radius=radius,
    )


@settings(max_examples=60, derandomize=True, deadline=None)
@given(configurations())
def test_to_dict_and_back_is_the_same_configuration(config):
    assert FmlConfig.from_dict(config.to_dict()) == config
    assert set(config.to_dict()) == {f.name for f in dataclasses.fields(FmlConfig)}


@settings(max_examples=12, derandomize=True, deadline=None)
@given(configurations())
def test_save_then_load_keeps_every_field(tmp_path_factory, config):
    grid = Grid((0.0, 0.0), (0.3, 0.2), 0.01)
    learner = FastMarchingLearner(grid, config)
    learner.learn([np.array([[0.03, 0.03], [0.15, 0.17], [0.27, 0.05]])])
    file = tmp_path_factory.mktemp("config") / "experience.npz"
    learner.save(file)
    loaded = FastMarchingLearner.load(file)
    for f in dataclasses.fields(FmlConfig):
        assert getattr(loaded.config, f.name) == getattr(config, f.name), f.name
    np.testing.assert_array_equal(loaded.velocity_map, learner.velocity_map)
