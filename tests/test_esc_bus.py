"""Opening buses from config: the udp_multicast namespace guard, bad interfaces, CLI mistakes → one line, exit 2."""

from __future__ import annotations

import copy
from pathlib import Path

import can
import pytest

from cuv_hil.cli import main
from cuv_hil.errors import UserError
from cuv_hil.esc.bus import can_id_of, message_of, network_interfaces, open_bus, require_private_namespace
from cuv_hil.esc.port import BusPort
from cuv_hil.esc.dronecan import CAN_EFF_FLAG, CAN_RTR_FLAG
from cuv_hil.esc.params import BusParams

HEADER = ("Inter-|   Receive                                                |  Transmit\n"
          " face |bytes    packets errs drop fifo frame compressed multicast|bytes    packets\n")


def _net_dev(tmp_path: Path, *names: str) -> Path:
    path = tmp_path / "dev"
    path.write_text(HEADER + "".join(f"  {n}:       0       0    0    0\n" for n in names))
    return path


def test_namespace_with_lo_alone_is_accepted(tmp_path: Path) -> None:
    path = _net_dev(tmp_path, "lo")
    assert network_interfaces(path) == ["lo"]
    require_private_namespace(path)


def test_namespace_with_other_interfaces_is_refused(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="has lo, eth0 interfaces, not lo alone"):
        require_private_namespace(_net_dev(tmp_path, "lo", "eth0"))
    with pytest.raises(UserError, match="refused"):
        open_bus(BusParams(interface="udp_multicast", channel="239.74.163.2"), net_dev=_net_dev(tmp_path, "lo", "eth0"))


def test_unreadable_namespace_is_refused(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="cannot read"):
        require_private_namespace(tmp_path / "missing")


def test_unknown_interface_is_a_user_error() -> None:
    with pytest.raises(UserError, match="cannot open CAN bus nosuchbus:x"):
        open_bus(BusParams(interface="nosuchbus", channel="x"))


def test_socketcan_without_the_device_is_a_user_error() -> None:
    with pytest.raises(UserError, match="cannot open CAN bus socketcan:vcan-missing"):
        open_bus(BusParams(interface="socketcan", channel="vcan-missing"))


def test_frame_conversions_keep_the_flags() -> None:
    message = message_of(CAN_EFF_FLAG | 0x10040615, b"\x01\xc0")
    assert message.arbitration_id == 0x10040615 and message.is_extended_id
    assert can_id_of(message) == CAN_EFF_FLAG | 0x10040615
    assert can_id_of(can.Message(arbitration_id=0x123, is_extended_id=False)) == 0x123
    assert can_id_of(can.Message(arbitration_id=5, is_extended_id=True, is_remote_frame=True)) == CAN_EFF_FLAG | CAN_RTR_FLAG | 5


def test_a_frame_is_a_message_whose_copies_share_its_immutable_data() -> None:
    # GIVEN a frame built by the codec's edge (from a bytearray, as a caller might hand it)
    frame = message_of(CAN_EFF_FLAG | 0x10040615, bytearray(b"\x01\xc0"))
    assert isinstance(frame, can.Message) and type(frame.data) is bytes and frame.dlc == 2
    assert frame.equals(can.Message(arbitration_id=0x10040615, is_extended_id=True, data=b"\x01\xc0"))
    # WHEN it is deep-copied and copied THEN the copies are new messages with equal fields and the same data object
    for clone in (copy.deepcopy(frame), copy.copy(frame)):
        assert clone is not frame and type(clone) is type(frame) and clone.equals(frame)
        assert clone.data is frame.data
        # AND their own fields can change without touching the original (python-can's virtual bus sets these)
        clone.timestamp, clone.channel, clone.is_rx = 12.5, "somewhere", False
        assert (frame.timestamp, frame.channel, frame.is_rx) == (0.0, None, True)
    # AND a channel object that could change is deep-copied, as can.Message does
    frame.channel = ["a", "list"]
    assert copy.deepcopy(frame).channel == frame.channel and copy.deepcopy(frame).channel is not frame.channel


def test_the_virtual_bus_hands_each_receiver_its_own_copy_of_a_frame() -> None:
    sender, *receivers = [can.Bus(interface="virtual", channel="test-frame-copies") for _ in range(3)]
    try:
        frame = message_of(CAN_EFF_FLAG | 0x10040615, b"\x01\xc0")
        sender.send(frame)
        got = [bus.recv(timeout=1.0) for bus in receivers]
        assert got[0] is not got[1] and all(m.equals(frame, timestamp_delta=None, check_channel=False) and m.is_rx for m in got)
        assert all(m.channel == "test-frame-copies" for m in got) and frame.channel is None
        assert [BusPort(bus).receive({"bus_errors": 0}) for bus in receivers] == [[], []]
        sender.send(frame)
        assert [BusPort(bus).receive({"bus_errors": 0}) for bus in receivers] == [[(CAN_EFF_FLAG | 0x10040615, b"\x01\xc0")]] * 2
    finally:
        for bus in (sender, *receivers):
            bus.shutdown()


@pytest.mark.parametrize("argv, text", [
    (["esc", "--duration", "-1"], "--duration -1.0: must be > 0"),
    (["esc", "--config", "/nonexistent.yaml", "--duration", "1"], "nonexistent"),
    (["esc", "--interface", "nosuchbus", "--duration", "0.1"], "cannot open CAN bus"),
    (["can", "dump", "--count", "0"], "--count 0: must be >= 1"),
    (["can", "dump", "--interface", "udp_multicast", "--duration", "0.1"], None),
])
def test_cli_mistakes_are_one_line_and_exit_2(argv, text, capsys, tmp_path) -> None:
    from cuv_hil.esc.bus import network_interfaces as names

    if text is None:
        if names() == ["lo"]:
            pytest.skip("running inside a namespace with lo alone")
        text = "udp_multicast refused"
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and text in err


def test_esc_command_runs_on_a_virtual_bus_for_its_duration(capsys) -> None:
    # GIVEN nothing else on the bus WHEN the ESCs run 0.3 s THEN a JSON summary: all idle, no errors
    import json

    assert main(["esc", "--interface", "virtual", "--channel", "cli-alone", "--duration", "0.3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["duty_pct"] == [0.0] * 6 and summary["bank"]["frames_out"] >= 6 * 4
    assert all(node["commands"] == 0 and node["timeouts"] == 0 for node in summary["nodes"])
