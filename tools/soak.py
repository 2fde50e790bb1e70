#!/usr/bin/env python3
"""The real-time soak of issue #9: `cuv-hil run --realtime` with a ground station hammering it.

Starts ``cuv-hil run --realtime`` (two processes, flight log on) for ``--minutes`` and, as
the ground station on its GCS link (pymavlink on 127.0.0.1, system 255 / component 190,
QGroundControl's ids):

- a heartbeat every second and MANUAL_CONTROL at 50 Hz;
- the full parameter list every 10 s (PARAM_REQUEST_LIST; what did not come is asked for
  by index with PARAM_REQUEST_READ, as QGroundControl does, then counted as failed);
- a 500-item mission upload every minute (MISSION_COUNT -> MISSION_REQUEST_INT(seq) <->
  MISSION_ITEM_INT -> MISSION_ACK, the items encoded by the mission runner's ground station).

It samples the resident memory (``VmRSS`` of ``/proc/PID/status``) of the plant and the
autopilot processes, and at the end checks the run's own summary (tick jitter, missed
deadlines) and that every message counted by each link's sent/received counters is in
the merged flight log, exactly (as ``tests/test_log_loop.py`` checks it). It prints the
figures as a table (``--json``: one JSON object) and exits 1 when a target is missed.

    .venv/bin/python tools/soak.py --minutes 3
    .venv/bin/python tools/soak.py --minutes 30 --chrt 10      # the loop under SCHED_FIFO 10 (root)

Only the run is given the real-time priority (``--chrt``); this ground station runs at the
caller's priority, as a GCS on another computer would. All traffic stays on 127.0.0.1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import cuv_hil.mavlink  # noqa: E402,F401  (MAVLink 2 before mavutil)
from pymavlink import mavutil  # noqa: E402

from cuv_hil.geo import GeoOrigin, ned_to_lat_lon  # noqa: E402
from cuv_hil.mavlink.gcs.dialect import mavlink  # noqa: E402
from cuv_hil.mission.ground_station import GCS_COMPONENT, GCS_SYSTEM, item_int  # noqa: E402
from cuv_hil.mission.items import FRAME_GLOBAL_RELATIVE_ALT, NAV_WAYPOINT, Item  # noqa: E402

TARGET = (1, 1)  # the autopilot's ids on the GCS link
JITTER_P99_TARGET_US = 1000.0  # issue #4: p99 jitter <= 1 ms at 250 Hz
RSS_GROWTH_TARGET_MB = 5.0  # issue #9: resident memory growth under 5 MB after warm-up
_LOOP_S = 0.002  # the ground station's step (its MANUAL_CONTROL period is 20 ms)
_END_MARGIN_S = 8.0  # no operation starts this close to the run's end (an upload takes ~2 s, its give-up 8 s)


# ----------------------------------------------------------------- the operations


@dataclass
class OpStats:
    done: int = 0
    failed: int = 0
    retries: int = 0  # requests sent again (a lost or late message), the operation still done
    seconds: list[float] = field(default_factory=list)  # duration of each one done
    failures: list[str] = field(default_factory=list)  # why, for the first few

    def fail(self, why: str) -> None:
        self.failed += 1
        if len(self.failures) < 10:
            self.failures.append(why)


class ParamList:
    """One PARAM_REQUEST_LIST; the missing indices asked for again by PARAM_REQUEST_READ."""

    def __init__(self, conn, now: float, stats: OpStats, *, quiet_s: float = 1.0, rounds: int = 3) -> None:
        self.conn, self.stats, self.started = conn, stats, now
        self.count: int | None = None
        self.seen: set[int] = set()
        self.quiet_s, self.rounds_left = quiet_s, rounds
        self.last_heard = now
        self.finished = False
        conn.mav.param_request_list_send(*TARGET)

    def on_message(self, msg, now: float) -> None:
        if msg.get_type() != "PARAM_VALUE":
            return
        self.count = msg.param_count
        if 0 <= msg.param_index < msg.param_count:
            self.seen.add(msg.param_index)
        self.last_heard = now
        if len(self.seen) == self.count:
            self.finished = True
            self.stats.done += 1
            self.stats.seconds.append(now - self.started)

    def step(self, now: float) -> None:
        if self.finished or now - self.last_heard < self.quiet_s:
            return
        if self.rounds_left == 0:
            self.finished = True
            self.stats.fail(f"param list at {self.started:.0f} s: {len(self.seen)} of {self.count} values")
            return
        self.rounds_left -= 1
        self.stats.retries += 1
        self.last_heard = now
        if self.count is None:
            self.conn.mav.param_request_list_send(*TARGET)
            return
        for index in sorted(set(range(self.count)) - self.seen):
            self.conn.mav.param_request_read_send(*TARGET, b"", index)


class MissionUpload:
    """MISSION_COUNT, then each MISSION_ITEM_INT the vehicle asks for, until its MISSION_ACK."""

    def __init__(self, conn, items: list, now: float, stats: OpStats, *, quiet_s: float = 2.0, retries: int = 3) -> None:
        self.conn, self.items, self.stats, self.started = conn, items, stats, now
        self.quiet_s, self.retries_left = quiet_s, retries
        self.last_heard = now
        self.requested = 0  # item requests answered
        self.finished = False
        self._send_count()

    def _send_count(self) -> None:
        self.conn.mav.mission_count_send(*TARGET, len(self.items), mavlink.MAV_MISSION_TYPE_MISSION)

    def on_message(self, msg, now: float) -> None:
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if getattr(msg, "mission_type", 0) != mavlink.MAV_MISSION_TYPE_MISSION or not 0 <= msg.seq < len(self.items):
                return
            self.conn.mav.send(self.items[msg.seq])
            self.requested += 1
            self.last_heard = now
        elif kind == "MISSION_ACK" and getattr(msg, "mission_type", 0) == mavlink.MAV_MISSION_TYPE_MISSION:
            self.finished = True
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                self.stats.done += 1
                self.stats.seconds.append(now - self.started)
                self.stats.retries += max(0, self.requested - len(self.items))
            else:
                self.stats.fail(f"mission upload at {self.started:.0f} s: MISSION_ACK type {msg.type}")

    def step(self, now: float) -> None:
        if self.finished or now - self.last_heard < self.quiet_s:
            return
        if self.retries_left == 0:
            self.finished = True
            self.stats.fail(f"mission upload at {self.started:.0f} s: vehicle silent after {self.requested} items")
            return
        self.retries_left -= 1
        self.stats.retries += 1
        self.last_heard = now
        self._send_count()  # the vehicle restarts the upload


def mission_items(n: int, origin: GeoOrigin) -> list:
    """``n`` waypoints on a 10 m-spaced lawnmower at 2 m depth, as MISSION_ITEM_INT messages."""
    out = []
    for seq in range(n):
        north, east = 10.0 * (seq // 20), 10.0 * (seq % 20 if (seq // 20) % 2 == 0 else 19 - seq % 20)
        lat, lon = ned_to_lat_lon(north, east, origin)
        item = Item(NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, math.nan), lat, lon, -2.0)
        out.append(item_int(item, seq, TARGET))
    return out


@dataclass
class GcsReport:
    connected_after_s: float | None = None
    heartbeats_sent: int = 0
    manual_control_sent: int = 0
    params: OpStats = field(default_factory=OpStats)
    missions: OpStats = field(default_factory=OpStats)
    received: dict[str, int] = field(default_factory=dict)
    bad_data: int = 0


class GroundStation:
    """Steps the operations on their periods once the vehicle has been heard."""

    def __init__(self, args: argparse.Namespace, origin: GeoOrigin) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=GCS_SYSTEM, source_component=GCS_COMPONENT, robust_parsing=True
        )
        self.port = self.conn.port.getsockname()[1]
        self.args = args
        self.items = mission_items(args.mission_items, origin)
        self.report = GcsReport()
        self.ops: list = []
        self.last_start_s = math.inf  # no operation is started after this: the vehicle would stop in the middle
        self._t0: float | None = None
        self._next_hb = self._next_manual = self._next_params = self._next_mission = 0.0

    def step(self, now: float, clock=None) -> None:
        """``clock()`` (the same time base as ``now``) stamps each message: an upload's
        requests and items can all be exchanged within one step."""
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            if clock is not None:
                now = clock()
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.report.bad_data += 1
                continue
            self.report.received[kind] = self.report.received.get(kind, 0) + 1
            if self._t0 is None and kind == "HEARTBEAT" and msg.get_srcSystem() == TARGET[0]:
                self._t0 = now  # udpin knows where the vehicle is from now on
                self.report.connected_after_s = now
                self._next_params = now + 1.0
                self._next_mission = now + 2.0
            for op in self.ops:
                op.on_message(msg, now)
        if self._t0 is None:
            return
        if now >= self._next_hb:
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.report.heartbeats_sent += 1
            self._next_hb = now + 1.0
        if now >= self._next_manual:
            # a gentle, slowly turning surge stick; z at its neutral 500
            x = int(300 * math.sin(0.2 * now))
            self.conn.mav.manual_control_send(TARGET[0], x, 0, 500, int(100 * math.sin(0.05 * now)), 0)
            self.report.manual_control_sent += 1
            self._next_manual += 1.0 / self.args.manual_hz
            if self._next_manual < now:  # never a burst after a pause of this process
                self._next_manual = now + 1.0 / self.args.manual_hz
        starting = now - self._t0 <= self.last_start_s
        if now >= self._next_params and starting:
            self.ops.append(ParamList(self.conn, now, self.report.params))
            self._next_params += self.args.param_period_s
        if now >= self._next_mission and starting:
            self.ops.append(MissionUpload(self.conn, self.items, now, self.report.missions))
            self._next_mission += self.args.mission_period_s
        for op in self.ops:
            op.step(now)
        self.ops = [op for op in self.ops if not op.finished]

    def close(self, now: float) -> None:
        for op in self.ops:  # still running when the vehicle stopped: neither done nor failed
            op.finished = True
        self.conn.close()


# -------------------------------------------------------------- process watching


def rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        return None
    return None


def children(pid: int) -> dict[str, int]:
    """The run's plant and autopilot processes by name (``python -m cuv_hil plant|autopilot``)."""
    found = {}
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return found
    for kid in kids:
        try:
            argv = Path(f"/proc/{kid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        for name in ("plant", "autopilot"):
            if name.encode() in argv:
                found[name] = int(kid)
    return found


def memory_figures(samples: list[tuple[float, int]], warmup_s: float) -> dict:
    """Growth from the end of warm-up to the end (and to the peak); the slope of a fit."""
    if not samples:
        return {"samples": 0}
    after = [(t, kb) for t, kb in samples if t >= warmup_s] or samples[-1:]
    base_kb, last_kb = after[0][1], after[-1][1]
    out = {
        "samples": len(samples),
        "start_mb": samples[0][1] / 1024,
        "at_warmup_mb": base_kb / 1024,
        "end_mb": last_kb / 1024,
        "peak_mb": max(kb for _, kb in samples) / 1024,
        "growth_mb": (last_kb - base_kb) / 1024,
        "peak_growth_mb": (max(kb for _, kb in after) - base_kb) / 1024,
    }
    if len(after) >= 3:
        n = len(after)
        mt = sum(t for t, _ in after) / n
        mk = sum(kb for _, kb in after) / n
        var = sum((t - mt) ** 2 for t, _ in after)
        slope_kb_s = sum((t - mt) * (kb - mk) for t, kb in after) / var if var > 0 else 0.0
        out["slope_mb_per_h"] = slope_kb_s * 3600 / 1024
    return out


# ------------------------------------------------------------------- the check


def message_counts(result: dict, log_path: str) -> dict:
    """Each link's counters against the merged log's per-topic counts (they must be equal)."""
    from cuv_hil.log import open_log

    counts = {t.topic: t.count for t in open_log(log_path).summary().topics}
    rows = []
    links = [("plant", "hil", result["plant"].get("link", {})), ("autopilot", "hil", result["autopilot"].get("link", {}))]
    links.append(("autopilot", "gcs", result["autopilot"].get("gcs", {}).get("link", {})))
    for side, link_name, link in links:
        for direction, counter in (("tx", "sent"), ("rx", "received")):
            logged = sum(n for topic, n in counts.items() if topic.startswith(f"/{side}/link/{link_name}/{direction}/"))
            rows.append({"link": f"{side} {link_name} {counter}", "counter": link.get(counter), "logged": logged})
    written = sum(result[side].get("log", {}).get("written", 0) for side in ("plant", "autopilot"))
    dropped = sum(result[side].get("log", {}).get("dropped", 0) for side in ("plant", "autopilot"))
    total = sum(counts.values())
    # the children leave their segments compact: the merge adds the decoded link messages
    decoded = sum(n for topic, n in counts.items() if re.search(r"/link/[^/]+/(tx|rx)/", topic))
    return {
        "links": rows,
        "log_messages": total,
        "decoded_by_merge": decoded,
        "written": written,
        "dropped": dropped,
        "exact": all(r["counter"] == r["logged"] for r in rows) and total - decoded == written
        and total == result.get("log", {}).get("messages") and dropped == 0,
    }


def run(args: argparse.Namespace) -> dict:
    from cuv_hil.system import load_run_config

    config = load_run_config(args.config)
    gcs_origin = config.autopilot.gcs.origin if config.autopilot.gcs is not None else None
    if gcs_origin is None:
        raise SystemExit("tools/soak.py: the run config has no GCS link (autopilot.gcs)")
    gcs = GroundStation(args, GeoOrigin(gcs_origin.lat_deg, gcs_origin.lon_deg))
    # the vehicle is heard before the plant's loop starts, so the loop ends later than this
    gcs.last_start_s = args.minutes * 60.0 - _END_MARGIN_S
    workdir = Path(tempfile.mkdtemp(prefix="cuv-hil-soak-"))
    log_path = args.log or str(workdir / "soak.mcap")
    duration_s = args.minutes * 60.0
    argv = [sys.executable, "-m", "cuv_hil", "run", *([args.config] if args.config else []), "--realtime",
            "--duration", f"{duration_s:g}", "--log", log_path, "--json", "--gcs", f"udpout:127.0.0.1:{gcs.port}"]  # fmt: skip
    for item in args.set:
        argv += ["--set", item]
    if args.chrt:
        argv = ["chrt", "-f", str(args.chrt), *argv]
    stdout_path, stderr_path = workdir / "run.json", workdir / "run.err"
    load_before = os.getloadavg()
    t0 = time.monotonic()
    with open(stdout_path, "wb") as out, open(stderr_path, "wb") as err:
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=out, stderr=err, cwd=ROOT)
    pids: dict[str, int] = {}
    rss: dict[str, list[tuple[float, int]]] = {"plant": [], "autopilot": []}
    loads: list[tuple[float, float]] = []
    next_sample = 0.0
    # start-up, then the merge of the children's segments (it decodes every link message: minutes for 30)
    deadline = duration_s + (args.grace_s if args.grace_s is not None else 180.0 + 0.5 * duration_s)
    try:
        while proc.poll() is None:
            now = time.monotonic() - t0
            if now > deadline:
                proc.terminate()
                try:
                    proc.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
                break
            gcs.step(now, lambda: time.monotonic() - t0)
            if now >= next_sample:
                if len(pids) < 2:
                    pids.update(children(proc.pid))
                if gcs.report.connected_after_s is not None:  # the loop runs: both sides are up
                    for name, pid in pids.items():
                        kb = rss_kb(pid)
                        if kb is not None:
                            rss[name].append((now - gcs.report.connected_after_s, kb))
                    loads.append((now, os.getloadavg()[0]))
                next_sample = now + args.sample_s
            time.sleep(_LOOP_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        gcs.close(time.monotonic() - t0)
    wall_s = time.monotonic() - t0
    try:
        result = json.loads(stdout_path.read_text())
    except ValueError:
        result = {"ok": False, "failed": ["run"], "plant": {}, "autopilot": {},
                  "error": stderr_path.read_text(errors="replace")[-2000:]}  # fmt: skip
    counts = message_counts(result, log_path) if result.get("ok") and Path(log_path).exists() else {"exact": False}
    warmup_s = min(args.warmup_s, duration_s / 3)
    report = {
        "minutes": args.minutes,
        "mission_items": args.mission_items,
        "chrt": args.chrt,
        "wall_s": wall_s,
        "run_ok": bool(result.get("ok")),
        "run_failed": result.get("failed", []),
        "run_errors": {k: result[k]["error"] for k in ("plant", "autopilot") if isinstance(result.get(k), dict) and "error" in result[k]}
        | ({"run": result["error"]} if "error" in result else {}),
        "exit_code": proc.returncode,
        "timing": result.get("plant", {}).get("timing", {}),
        "memory": {name: memory_figures(samples, warmup_s) for name, samples in rss.items()},
        "warmup_s": warmup_s,
        "messages": counts,
        "gcs": asdict(gcs.report),
        "autopilot_gcs": {k: v for k, v in result.get("autopilot", {}).get("gcs", {}).items() if k != "link"},
        "load_average": {"before": load_before, "during_mean_1min": sum(v for _, v in loads) / len(loads) if loads else None,
                         "after": os.getloadavg()},  # fmt: skip
        "log": log_path if args.log else None,
    }
    report["targets"] = targets(report)
    shutil.rmtree(workdir, ignore_errors=True)  # the log is kept only where --log put it
    return report


def targets(r: dict) -> dict[str, bool]:
    t = r["timing"]
    g = r["gcs"]
    return {
        "run ok": r["run_ok"],
        "jitter p99 <= 1 ms": t.get("jitter_p99_us", math.inf) <= JITTER_P99_TARGET_US,
        "no missed deadline": t.get("missed_deadlines", 1) == 0,
        "plant RSS growth < 5 MB": r["memory"]["plant"].get("growth_mb", math.inf) < RSS_GROWTH_TARGET_MB,
        "autopilot RSS growth < 5 MB": r["memory"]["autopilot"].get("growth_mb", math.inf) < RSS_GROWTH_TARGET_MB,
        "every message in the log": bool(r["messages"].get("exact")),
        "no GCS operation failed": g["params"]["failed"] == 0 and g["missions"]["failed"] == 0
        and g["params"]["done"] > 0 and g["missions"]["done"] > 0,
    }


# ------------------------------------------------------------------- printing


def print_table(r: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    t, g, m = r["timing"], r["gcs"], r["messages"]
    table = Table(title=f"cuv-hil soak: {r['minutes']:g} min real time at 250 Hz" + (f", chrt -f {r['chrt']}" if r["chrt"] else ""))
    for col in ("measure", "value", "target", "met"):
        table.add_column(col)
    ok = r["targets"]

    def row(name: str, value: str, target: str = "", key: str | None = None) -> None:
        met = "" if key is None else ("yes" if ok[key] else "[bold red]NO[/]")
        table.add_row(name, value, target, met)

    row("run", "ok" if r["run_ok"] else f"FAILED {r['run_failed']}", "ok", "run ok")
    row("ticks", str(t.get("ticks", "-")))
    row("tick jitter p50 / p99 / max", f"{t.get('jitter_p50_us', math.nan):.1f} / {t.get('jitter_p99_us', math.nan):.0f} / "
        f"{t.get('jitter_max_us', math.nan):.0f} us", "p99 <= 1000 us", "jitter p99 <= 1 ms")  # fmt: skip
    row("missed deadlines", str(t.get("missed_deadlines", "-")), "0", "no missed deadline")
    for name in ("plant", "autopilot"):
        mem = r["memory"][name]
        if not mem.get("samples"):
            row(f"{name} RSS", "not sampled", "< 5 MB growth", f"{name} RSS growth < 5 MB")
            continue
        row(f"{name} RSS start / after {r['warmup_s']:.0f} s / end", f"{mem['start_mb']:.1f} / {mem['at_warmup_mb']:.1f} / "
            f"{mem['end_mb']:.1f} MB")  # fmt: skip
        slope = f", fit {mem['slope_mb_per_h']:+.1f} MB/h" if "slope_mb_per_h" in mem else ""
        row(f"{name} RSS growth after warm-up (peak)", f"{mem['growth_mb']:+.2f} MB ({mem['peak_growth_mb']:+.2f}){slope}",
            "< 5 MB", f"{name} RSS growth < 5 MB")  # fmt: skip
    for link in m.get("links", []):
        row(f"{link['link']}: counter / in log", f"{link['counter']} / {link['logged']}", "equal")
    if "log_messages" in m:
        row("log messages: written by the parts + decoded by the merge / dropped",
            f"{m['log_messages']} = {m['written']} + {m['decoded_by_merge']} / {m['dropped']}", "equal, 0 dropped",
            "every message in the log")  # fmt: skip
    else:
        row("messages in the log", "not checked (no log)", "", "every message in the log")
    for name, label in (("params", "parameter lists"), ("missions", f"{r['mission_items']}-item mission uploads")):
        s = g[name]
        secs = sorted(s["seconds"])
        median = f", median {secs[len(secs) // 2]:.2f} s, max {secs[-1]:.2f} s" if secs else ""
        row(f"{label} done / failed (retries)", f"{s['done']} / {s['failed']} ({s['retries']}){median}", "0 failed",
            "no GCS operation failed")  # fmt: skip
    row("MANUAL_CONTROL / heartbeats sent", f"{g['manual_control_sent']} / {g['heartbeats_sent']}")
    la = r["load_average"]
    during = f"{la['during_mean_1min']:.2f}" if la["during_mean_1min"] is not None else "-"
    row("load average before / during (mean) / after", f"{la['before'][0]:.2f} / {during} / {la['after'][0]:.2f}")
    Console().print(table)
    for name in ("params", "missions"):
        for why in g[name]["failures"]:
            print(f"  failed: {why}")
    for part, error in r["run_errors"].items():
        print(f"  {part}: {error}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="The real-time soak of issue #9 (a ground station hammering the GCS link).")
    parser.add_argument("config", nargs="?", help="run config (default configs/default.yaml)")
    parser.add_argument("--minutes", type=float, default=30.0, help="real-time minutes (default 30)")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    parser.add_argument("--chrt", type=int, default=0, metavar="PRIO", help="run the loop under chrt -f PRIO (root)")
    parser.add_argument("--log", metavar="FILE", help="keep the flight log here (default: a temporary file)")
    parser.add_argument("--warmup-s", type=float, default=60.0, help="memory growth is counted after this (at most a third of the run)")
    parser.add_argument("--sample-s", type=float, default=2.0, help="memory sampling period")
    parser.add_argument("--param-period-s", type=float, default=10.0)
    parser.add_argument("--mission-period-s", type=float, default=60.0)
    parser.add_argument("--mission-items", type=int, default=500)
    parser.add_argument("--manual-hz", type=float, default=50.0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="passed to cuv-hil run")
    parser.add_argument("--grace-s", type=float, help="the run is stopped this long after its duration (default 180 s + half the duration)")
    args = parser.parse_args(argv)
    if not args.minutes > 0 or args.mission_items < 1 or not args.manual_hz > 0 or args.sample_s <= 0:
        parser.error("--minutes, --manual-hz, --sample-s must be > 0 and --mission-items >= 1")
    if args.chrt and shutil.which("chrt") is None:
        parser.error("--chrt: chrt is not installed")
    report = run(args)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print_table(report)
    return 0 if all(report["targets"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
