"""Write the seed corpora of tests/fuzz_corpus/ from real traffic (deterministic but for the
MCAP file, whose metadata holds the wall-clock time it was written).

- hil_autopilot: the plant's real tick datagrams (tick_messages of the shipped config,
  packed as the plant's Link packs them), a MANUAL_CONTROL, a re-sent and an old tick;
- hil_plant: the autopilot's real answers (both actuator encoders);
- gcs_server: a ground station's real requests (heartbeat, commands, parameters, mission upload,
  manual control, FTP), signed with the harness's key where the seed's flag says so;
- dronecan_frames: the frames of tests/vectors/reassembly.json;
- config_loader: the shipped run config and its parts;
- mission_loader: the shipped missions, as YAML, QGC .plan and .waypoints;
- mcap_reader: a small flight log written by the real Recorder.

    .venv/bin/python tools/fuzz/make_corpus.py
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

import cuv_hil.mavlink  # noqa: F401,E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from cuv_hil.autopilot.allocation import thrust_to_duty_pct  # noqa: E402
from cuv_hil.autopilot.outputs import ENCODERS  # noqa: E402
from cuv_hil.config import with_overrides  # noqa: E402
from cuv_hil.plant.hil_encoder import tick_messages  # noqa: E402
from cuv_hil.system import build_plant, close_all, load_run_config  # noqa: E402

ROOT = harness.ROOT


def _write(target: str, data: bytes) -> None:
    d = harness.corpus_dir(target)
    d.mkdir(parents=True, exist_ok=True)
    (d / hashlib.sha1(data).hexdigest()).write_bytes(data)


def _packer(system: int, component: int) -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=system, srcComponent=component)


def plant_ticks(n: int) -> list[list]:
    config = with_overrides(load_run_config(), {"bridge.link": "udpout:127.0.0.1:9"})
    bridge, closers = build_plant(config)
    try:
        ticks = []
        for i in range(n):
            truth = bridge.vehicle.truth()
            ticks.append(tick_messages(truth, bridge.sensors.sample(truth), bridge.origin,
                                       dvl_variance_m2ps2=bridge.dvl_variance_m2ps2, send_truth=True))
            bridge.vehicle.step((5.0, 5.0, 2.0, 2.0, 2.0, 2.0), bridge.params.tick_ns)
        return ticks
    finally:
        close_all(closers)


def hil_autopilot() -> None:
    a = load_run_config().autopilot
    mav = _packer(a.plant_system_id, a.plant_component_id)
    ticks = [b"".join(m.pack(mav) for m in msgs) for msgs in plant_ticks(300)]
    manual = mavlink2.MAVLink_manual_control_message(a.system_id, 400, 0, 700, -200, 0).pack(mav)
    _write("hil_autopilot", harness.pack_datagrams(0, ticks[:3]))
    _write("hil_autopilot", harness.pack_datagrams(1, ticks[:3]))  # perfect sensors
    _write("hil_autopilot", harness.pack_datagrams(4 << 2, ticks[250:254]))  # AUTO requested (GPS ticks at 1 s)
    _write("hil_autopilot", harness.pack_datagrams(2 << 2, [ticks[0], ticks[1], ticks[1], ticks[0], manual + ticks[2]]))
    _write("hil_autopilot", harness.pack_datagrams(2, [ticks[5][:40], ticks[6]]))  # a cut frame, raw


def hil_plant() -> None:
    config = load_run_config()
    a = config.autopilot
    mav = _packer(a.system_id, a.component_id)
    fit = a.navigation.allocation.fit
    for name, encode in ENCODERS.items():
        out = a.output.model_copy(update={"message": name})
        answers = []
        for i, thrust in enumerate(((0.0,) * 6, (30.0, 30.0, 1.5, 1.5, 1.5, 1.5), (-40.0, 40.0, -10.0, 10.0, 0.0, 42.0))):
            duty = tuple(thrust_to_duty_pct(f, fit) for f in thrust)
            answers.append(encode(i * 4000, duty, True, out, a.navigation.allocation.pwm).pack(mav))
        _write("hil_plant", harness.pack_datagrams(0, answers))
        _write("hil_plant", harness.pack_datagrams(1, answers))  # real-time path


def gcs() -> None:
    mav = _packer(255, 190)
    m = mavlink2
    msgs = [
        m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
        m.MAVLink_command_long_message(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
        m.MAVLink_command_long_message(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0),
        m.MAVLink_command_long_message(1, 1, m.MAV_CMD_DO_SET_MODE, 0, 1, 2, 0, 0, 0, 0, 0),
        m.MAVLink_command_long_message(1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 33, 100000, 0, 0, 0, 0, 0),
        m.MAVLink_command_int_message(1, 1, 0, m.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0, -436150000, 1727300000, 0),
        m.MAVLink_param_request_list_message(1, 1),
        m.MAVLink_param_request_read_message(1, 1, b"", 0),
        m.MAVLink_param_set_message(1, 1, b"SYSID_THISMAV", 1.0, m.MAV_PARAM_TYPE_REAL32),
        m.MAVLink_mission_count_message(1, 1, 2, 0),
        m.MAVLink_mission_item_int_message(1, 1, 0, m.MAV_FRAME_GLOBAL_INT, m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, -436150000, 1727300000, 2.0, 0),
        m.MAVLink_mission_item_int_message(1, 1, 1, m.MAV_FRAME_GLOBAL_INT, m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, -436140000, 1727310000, 2.0, 0),
        m.MAVLink_mission_request_list_message(1, 1, 0),
        m.MAVLink_mission_request_int_message(1, 1, 0, 0),
        m.MAVLink_mission_set_current_message(1, 1, 1),
        m.MAVLink_mission_clear_all_message(1, 1, 0),
        m.MAVLink_manual_control_message(1, 500, 0, 600, 100, 0),
        m.MAVLink_file_transfer_protocol_message(0, 1, 1, bytes(251)),
    ]
    frames = [x.pack(mav) for x in msgs]
    _write("gcs_server", harness.pack_datagrams(0, frames[:1] + frames[6:9]))
    _write("gcs_server", harness.pack_datagrams(0, frames[:6]))
    _write("gcs_server", harness.pack_datagrams(0, frames[:1] + frames[9:15]))
    _write("gcs_server", harness.pack_datagrams(0, [b"".join(frames)]))
    _write("gcs_server", harness.pack_datagrams(0, frames[15:]))


def dronecan() -> None:
    vectors = json.loads((ROOT / "tests" / "vectors" / "reassembly.json").read_text())
    for case in vectors["reassembly"]:
        out = bytearray((0,))
        t_us = 0
        for f in case["frames"]:
            data = bytes.fromhex(f["data_hex"])
            dt = min(255, round((max(0, f["t_us"] - t_us) / 40) ** 0.5))  # the harness's dt = b² × 40 µs
            t_us += dt * dt * 40
            out += bytes((dt,)) + int(f["can_id"], 16).to_bytes(4, "little") + bytes((len(data),)) + data
        _write("dronecan_frames", bytes(out))


def config() -> None:
    configs = ROOT / "configs"
    _write("config_loader", (configs / "default.yaml").read_bytes())
    for part in ("vehicle/canterbury.yaml", "sensors/default.yaml", "autopilot/default.yaml"):
        text = (configs / "default.yaml").read_text()
        key = part.split("/")[0]
        inline = (configs / part).read_text()
        body = "".join("  " + line + "\n" for line in inline.splitlines())
        _write("config_loader", text.replace(f"{key}: {part}", f"{key}:\n{body}").encode())


def mission_loader() -> None:
    from cuv_hil.geo import GeoOrigin
    from cuv_hil.mission.mission_file import load_mission
    from cuv_hil.mission.qgc_plan import export_plan
    from cuv_hil.mission.wpl import export_wpl

    origin = GeoOrigin(-43.615, 172.730)  # the harness's run origin
    for path in sorted((ROOT / "configs" / "missions").glob("*.yaml")):
        _write("mission_loader", b"\x00" + path.read_bytes())
        mission = load_mission(path)
        _write("mission_loader", b"\x01" + export_plan(mission, origin).encode())
        _write("mission_loader", b"\x02" + export_wpl(mission, origin).encode())


def mcap() -> None:
    sys.path.insert(0, str(ROOT / "tests"))
    from log_fixtures import write_flight

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "seed.mcap"
        write_flight(path, seconds=0.3)
        data = path.read_bytes()
    _write("mcap_reader", data)
    _write("mcap_reader", data[: len(data) * 2 // 3])  # a flight cut short, as by a crash


if __name__ == "__main__":
    for make in (hil_autopilot, hil_plant, gcs, dronecan, config, mission_loader, mcap):
        make()
