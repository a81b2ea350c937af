"""A station's diagrams are freed with its Station (pydrake alone keeps a Diagram with Python
systems alive for good: :mod:`fml_drake.systems.station.lifetime`)."""

import gc
import weakref

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from _systems_support import hand_drawn_learner
from fml_drake.systems.runs.pipeline import simulation_diagram
from fml_drake.systems.station import lifetime as mut
from fml_drake.systems.station.diagram import MakeStation, make_workcell


class _Holder(LeafSystem):
    """A Python system with an output port and an event (what makes pydrake keep it), holding an array."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("y", 1, self._calc)
        self.DeclarePeriodicPublishEvent(0.1, 0.0, self._publish)
        self.payload = np.zeros(4)

    def _calc(self, context, output):
        output.SetFromVector(self.payload[:1])

    def _publish(self, context):
        pass


class _Sentinel:
    pass


def test_a_released_diagram_is_freed_with_what_its_python_systems_held():
    builder = DiagramBuilder()
    holder = builder.AddSystem(_Holder())
    diagram = builder.Build()
    refs = weakref.ref(diagram), weakref.ref(holder.payload)
    mut.release_diagram(diagram)
    del builder, holder, diagram
    gc.collect()
    assert [ref() is None for ref in refs] == [True, True]


@pytest.fixture(scope="module", params=["default", "box_slides_across"])
def cell(request):
    """A scene on a 3 cm grid with a learner of three hand-drawn moves (no teaching); the second perceives."""
    workcell = make_workcell(request.param, resolution=0.03)
    return workcell, hand_drawn_learner(workcell)


def _station_refs(cell):
    workcell, learner = cell
    station = MakeStation(workcell, learner=learner)
    diagram, logs = simulation_diagram(station, workcell.scenario.task.goal)
    context = diagram.CreateDefaultContext()
    station.report(context)  # evaluates the planner's output port
    station.planner.sentinel = _Sentinel()  # an object the planner alone holds
    refs = {"simulation diagram": weakref.ref(diagram), "station diagram": weakref.ref(station.diagram),
            "what the planner holds": weakref.ref(station.planner.sentinel)}
    return station, refs


def test_the_station_and_its_simulation_diagram_are_freed_with_the_station(cell):
    station, refs = _station_refs(cell)
    assert station.perceives == (cell[0].scenario.name == "box_slides_across")
    del station
    gc.collect()
    assert {name: ref() is None for name, ref in refs.items()} == {name: True for name in refs}


def test_a_handle_on_the_station_plant_keeps_its_diagrams_alive_and_usable(cell):
    station, refs = _station_refs(cell)
    plant, nq = station.scene.plant, station.scene.plant.num_positions()
    del station
    gc.collect()
    assert refs["simulation diagram"]() is not None  # the plant lives in it
    assert plant.num_positions() == nq
    del plant
    gc.collect()
    assert refs["simulation diagram"]() is None


def test_teaching_frees_its_diagram_and_keeps_what_it_recorded(monkeypatch):
    """Each move is taught in a diagram of its own (plant, virtual hand, recorder), freed once
    the recording is out; what it returns stays whole."""
    from fml_drake.systems.teaching import kinesthetic

    made = []
    build = kinesthetic._teaching_diagram

    def recording(*args, **kwargs):
        built = build(*args, **kwargs)
        made.append(weakref.ref(built[0]))
        return built

    monkeypatch.setattr(kinesthetic, "_teaching_diagram", recording)
    workcell = make_workcell("default", resolution=0.03)
    demo = workcell.scenario.task.demonstrations[0]
    result = kinesthetic.teach(workcell, demo.via_points, speed=demo.speed, tremor=demo.tremor, seed=0)
    gc.collect()
    assert len(made) == 1 and made[0]() is None
    assert np.all(np.isfinite(result.q_trace)) and len(result.points_B) > 10
    np.testing.assert_allclose(result.points_W[-1], demo.via_points[-1], atol=0.02)
    np.testing.assert_allclose(result.tool_trace_W[-1], workcell.scene.X_WE(result.q_final).translation(), atol=1e-9)
