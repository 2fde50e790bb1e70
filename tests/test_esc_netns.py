"""Two processes on one CAN bus over python-can udp_multicast, inside a private network namespace.

`cuv-hil esc` (six ESC nodes) and a gateway process (tests/esc_gateway_peer.py) exchange real
frames as multicast datagrams on the namespace's loopback; outside the namespace the
ESC command must refuse udp_multicast.
"""

from __future__ import annotations

import json
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cuv_hil.esc.dronecan import ERROR_COUNTERS

ROOT = Path(__file__).parent.parent
GROUP = "239.74.163.2"
PWM = [1900, 1100, 1500, 1700, 1300, 1600]
PORT = 43113  # python-can udp_multicast's default port


def _namespaces_work() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip not installed"
    done = subprocess.run(["unshare", "--net", "--", "sh", "-c", "ip link set lo up"], capture_output=True, timeout=20)
    return None if done.returncode == 0 else f"cannot create a network namespace: {done.stderr.decode().strip()}"


pytestmark = pytest.mark.netns


def test_esc_and_gateway_processes_exchange_frames_over_udp_multicast(tmp_path: Path) -> None:
    reason = _namespaces_work()
    if reason:
        pytest.skip(reason)
    py = shlex.quote(sys.executable)
    esc = (f"{py} -m cuv_hil esc --interface udp_multicast --channel {GROUP} --duration 6 --json "
           f"> {tmp_path}/esc.json 2> {tmp_path}/esc.err")
    gateway = (f"{py} {shlex.quote(str(ROOT / 'tests' / 'esc_gateway_peer.py'))} --interface udp_multicast "
               f"--channel {GROUP} --duration 1.5 --listen 1.5 --garbage-port {PORT} --pwm {','.join(map(str, PWM))} "
               f"> {tmp_path}/gw.json 2> {tmp_path}/gw.err")
    # the dump starts first and outlasts the ESCs, so it hears the gateway's whole command phase
    dump = (f"{py} -m cuv_hil can dump --interface udp_multicast --channel {GROUP} --duration 10 --json "
            f"> {tmp_path}/dump.jsonl 2> {tmp_path}/dump.err")
    script = f"ip link set lo up && ip route add 224.0.0.0/4 dev lo && {{ {dump} & }} && {{ {esc} & }} && {gateway}; wait"
    # GIVEN both processes in one new namespace WHEN they run THEN both end by themselves
    done = subprocess.run(["unshare", "--net", "--", "sh", "-c", script], cwd=ROOT, timeout=90, capture_output=True)
    assert done.returncode == 0, (done.stderr, (tmp_path / "esc.err").read_text(), (tmp_path / "gw.err").read_text())
    esc_out = json.loads((tmp_path / "esc.json").read_text())
    gw_out = json.loads((tmp_path / "gw.json").read_text())

    # THEN the gateway heard every ESC, each at its commanded duty
    commanded = gw_out["commanded"]
    for index, status in enumerate(commanded):
        assert status is not None and status["esc_index"] == index and status["source_node_id"] == 21 + index
    assert [s["power_rating_pct"] for s in commanded] == [100, 100, 0, 50, 50, 25]
    assert [s["rpm"] > 0 for s in commanded] == [True, False, False, True, False, True]
    # AND within 1.5 s of the last command every ESC reports duty 0, the armed ones one timeout
    # (ESC 2 was commanded 1500 µs = 0: never armed, so it cannot time out)
    assert [(s["power_rating_pct"], s["rpm"], s["error_count"]) for s in gw_out["after"]] == [
        (0, 0, 1), (0, 0, 1), (0, 0, 0), (0, 0, 1), (0, 0, 1), (0, 0, 1)]
    assert sorted(gw_out["node_statuses"]) == [str(21 + i) for i in range(6)]
    assert gw_out["counters"]["own_node"] > 0  # multicast returns our own frames: ignored
    assert not any(gw_out["counters"][k] for k in ERROR_COUNTERS if k != "own_node")
    # AND every ESC took commands, then stopped by its timeout once the gateway had gone
    for node in esc_out["nodes"]:
        assert node["commands"] > 50 and node["timeouts"] == (0 if node["esc_index"] == 2 else 1)
        assert not any(node[k] for k in ERROR_COUNTERS if k != "own_node")
    assert esc_out["duty_pct"] == [0.0] * 6
    # AND the gateway's hostile datagrams (not python-can frames) were counted and dropped on both sides
    assert esc_out["bank"]["bus_errors"] > 0 and gw_out["counters"]["bus_errors"] > 0
    # AND a third process, `cuv-hil can dump`, decoded the traffic: one JSON line per transfer
    lines = [json.loads(line) for line in (tmp_path / "dump.jsonl").read_text().splitlines()]
    types = {line["type"] for line in lines}
    assert {"uavcan.equipment.esc.RawCommand", "uavcan.equipment.esc.Status", "uavcan.protocol.NodeStatus"} <= types
    commands = [line["fields"]["cmd"] for line in lines if line["data_type_id"] == 1030]
    assert commands and all(c == [8191, -8191, 0, 4096, -4096, 2048] for c in commands)


def test_udp_multicast_is_refused_outside_a_private_namespace(capsys) -> None:
    from cuv_hil.cli import main
    from cuv_hil.esc.bus import network_interfaces

    if network_interfaces() == ["lo"]:
        pytest.skip("this test itself runs in a namespace with lo alone")
    assert main(["esc", "--interface", "udp_multicast", "--channel", GROUP, "--duration", "1", "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "udp_multicast refused" in err and "lo alone" in err
