"""The live meshcat server a run starts to record its playback, bound to this machine by default.

Drake's ``StartMeshcat()`` listens on every network interface (host ``"*"``): while a run lasts,
anyone who can reach the machine could open ``http://<machine>:7000``, watch the scene and use
its controls. The runs here start their server with :func:`start_meshcat`, which listens on
``localhost`` only unless asked otherwise.
"""

from __future__ import annotations

import sys

from pydrake.geometry import Meshcat, MeshcatParams

__all__ = ["LOCAL_HOST", "REMOTE_HOST", "add_meshcat_host_argument", "start_meshcat"]

LOCAL_HOST = "localhost"
"""The default host: only programs on this machine can connect."""

REMOTE_HOST = "*"
"""Every network interface (Drake's own default): anyone on the network can connect."""


def start_meshcat(host: str = LOCAL_HOST, *, port: int | None = None, say=None):
    """A new ``Meshcat`` server listening on ``host`` (``"localhost"``, ``"*"`` or an address).

    Args:
        host: where to listen; anything but a loopback name is announced through ``say``
            (default: stderr), since the viewer and its controls are then open to the network.
        port: the TCP port (None: Drake's choice, the first free one from 7000).
        say: called with the warning line for a non-local host.

    Raises:
        RuntimeError: Meshcat cannot start (e.g. ``DRAKE_ALLOW_NETWORK`` forbids it).
    """
    if not isinstance(host, str) or not host:
        raise ValueError(f"the meshcat host must be a non-empty string such as 'localhost' or '*', got {host!r}")
    params = MeshcatParams()
    params.host = host
    if port is not None:
        params.port = int(port)
    meshcat = Meshcat(params)
    if host not in (LOCAL_HOST, "127.0.0.1", "::1"):
        (say or _stderr)(f"meshcat listens on {host!r}, port {meshcat.port()}: anyone who can reach this machine "
                         "can watch the run and use the viewer's controls while it lasts")
    return meshcat


def add_meshcat_host_argument(parser) -> None:
    """The ``--meshcat-host`` option of the commands that record a meshcat page."""
    parser.add_argument("--meshcat-host", default=LOCAL_HOST, metavar="HOST",
                        help="where the live meshcat server that records the HTML listens: 'localhost' (only this "
                             "machine can connect) or '*' / an address for remote viewing (anyone who can reach the "
                             "machine can then watch the run and use the viewer's controls)")


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)
