"""Freeing a Diagram that has Python systems in it, once nothing uses it any more.

pydrake 1.51.1 never frees a Python ``LeafSystem`` that is in a Diagram or has declared a port
or an event (Drake's GitHub reports RobotLocomotion/drake#22515, #23930 and #24162): its
callbacks, held in C++, refer to it where Python's garbage collector cannot see them, and the
``ref_cycle`` links pydrake sets between a system, its ports and its Diagram (sets in their
``_pydrake_internal_ref_cycle_peers`` attribute) then keep the whole Diagram alive with it, and
any Diagram it is built into: plants, scene graph, render engines, camera images, and all
that the Python systems hold (the planner's maps, the check's collision checkers). A station's
run left 0.58 GB behind in its process this way (``benchmarks/bench_run_memory.py``).

:func:`release_diagram` drops those links on the Python systems and their ports and empties
the Python systems' attributes. The links among pydrake's own systems stay, so the Diagram is
deleted once no Python handle on it or on one of its pydrake systems is left (a handle kept on
its plant keeps it whole and usable); what stays behind is a small shell per Python system. Run
it only when nothing will use the Diagram's Python systems, or a context or Simulator of it,
again: :class:`~fml_drake.systems.station.diagram.Station` runs it when it is garbage-collected.
pydrake 1.58.0 frees a simple Python system with a port or an event by itself, but still not a
station's diagrams (measured: ``tests/test_run_memory.py`` fails there without the release).
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram

__all__ = ["release_diagram"]

# the attribute in which pydrake's ref_cycle keeps the objects an object keeps alive
_PEERS = "_pydrake_internal_ref_cycle_peers"


def _systems(diagram) -> list:
    """``diagram`` and every system in it, nested diagrams and their systems included."""
    found, stack = [], [diagram]
    while stack:
        system = stack.pop()
        found.append(system)
        if isinstance(system, Diagram):
            stack.extend(system.GetSystems())
    return found


def _drop_peers(obj) -> None:
    """Drop the ref_cycle links ``obj`` holds (the objects it keeps alive)."""
    attributes = getattr(obj, "__dict__", None)
    if attributes is not None:
        attributes.pop(_PEERS, None)


def _is_python_system(system) -> bool:
    return not type(system).__module__.startswith("pydrake")


def release_diagram(diagram) -> None:
    """Drop the ref_cycle links of ``diagram``'s Python systems (nested diagrams' included) and of
    their ports, and empty those systems' attributes, so that ``diagram`` is deleted with its last
    handle (see the module docstring). Call it only when nothing will use ``diagram``'s Python
    systems, or a context or Simulator of it, again."""
    for system in filter(_is_python_system, _systems(diagram)):
        # the ports first: asking a system for a port links the port to it again
        for port in ([system.get_input_port(i) for i in range(system.num_input_ports())]
                     + [system.get_output_port(i) for i in range(system.num_output_ports())]):
            _drop_peers(port)
        vars(system).clear()
