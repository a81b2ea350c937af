"""The live meshcat server of a run listens on this machine only, unless asked otherwise.

The check is made as a client on the network would see it: in a network namespace of the
test's own (``unshare -n``, a veth pair with a private address, no route out), the meshcat a
run starts (the loop's, the experiments' and the pour's: one skeleton) and one of an explicit
remote request are started, and a TCP connection is tried on the loopback address and on the
namespace's non-loopback address.
"""

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("pydrake")

ADDRESS = "10.77.0.1"  # lives only inside the test's own network namespace

PROBE = textwrap.dedent(f"""
    import json, socket
    from fml_drake.systems.runs.skeleton import meshcat_for
    from fml_drake.systems.playback.viewer import start_meshcat

    def connects(address, port):
        try:
            socket.create_connection((address, port), timeout=2).close()
            return True
        except OSError:
            return False

    warnings = []
    servers = {{"run": meshcat_for(None, True)[0], "remote": start_meshcat("*", say=warnings.append)}}
    print(json.dumps({{name: {{"port": m.port(), "loopback": connects("127.0.0.1", m.port()),
                              "network": connects("{ADDRESS}", m.port())}} for name, m in servers.items()}}
                     | {{"warnings": warnings}}))
""")

SETUP = (f"ip link set lo up && ip link add fml0 type veth peer name fml1 && ip addr add {ADDRESS}/24 dev fml0 "
         "&& ip link set fml0 up && ip link set fml1 up")


def _in_own_network(command: list[str]) -> subprocess.CompletedProcess:
    script = f"{SETUP} && exec \"$@\""
    return subprocess.run(["unshare", "-n", "sh", "-c", script, "sh", *command], capture_output=True, text=True,
                          timeout=120, env=dict(os.environ, DRAKE_ALLOW_NETWORK="meshcat"))


def _namespaces_available() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "needs util-linux's unshare and iproute2's ip"
    probe = _in_own_network(["true"])
    return None if probe.returncode == 0 else f"cannot make a network namespace here: {probe.stderr.strip()}"


def test_a_runs_meshcat_refuses_connections_on_a_non_loopback_address():
    reason = _namespaces_available()
    if reason is not None:
        pytest.skip(reason)
    done = _in_own_network([sys.executable, "-c", PROBE])
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["run"]["loopback"], f"a run's meshcat does not answer on 127.0.0.1 ({seen})"
    assert not seen["run"]["network"], f"a run's meshcat accepts connections on {ADDRESS} ({seen})"
    # asked for remote viewing, the same probe connects from the network: the probe can see it
    assert seen["remote"]["network"] and seen["remote"]["loopback"], seen
    assert len(seen["warnings"]) == 1 and "anyone who can reach this machine" in seen["warnings"][0]


def test_start_meshcat_refuses_a_host_that_is_not_a_name():
    from fml_drake.systems.playback.viewer import start_meshcat

    for bad in ("", None, 7000):
        with pytest.raises(ValueError, match="meshcat host"):
            start_meshcat(bad)


def test_the_commands_offer_remote_viewing_and_default_to_localhost():
    from fml_drake.cli import build_parser

    for argv in (["loop"], ["experiment", "1"]):
        assert build_parser(argv).parse_args(argv).meshcat_host == "localhost"
        assert build_parser(argv).parse_args(argv + ["--meshcat-host", "*"]).meshcat_host == "*"
