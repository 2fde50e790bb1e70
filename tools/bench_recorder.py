#!/usr/bin/env python3
"""The flight recorder's own cost per tick, old code against new, on a real run's records.

Captures the hot-path calls (``stage``, ``append_many``, ``append``) a real single-process
lockstep run makes of its :class:`~cuv_hil.log.recorder.Recorder` -- channel ids, times,
bytes, with the clock's time at each call -- then replays them, interleaved, into this
tree's recorder and into the recorder and segment writer of a git revision (``--against``,
read with ``git show`` into a temporary folder), each with its own fresh segment and the
same channels. What is timed is the replay loop only (the calls, the packing, zstd, the
flushes it triggers); the producers' work is not in it. Prints CPU and wall time per tick
(medians), with the load average before and after.

    .venv/bin/python tools/bench_recorder.py --against HEAD~3 [--seconds 10] [--rounds 7]

``--callgrind MODE`` runs one replay for ``valgrind --tool=callgrind`` instead
(``new``/``old``/``none``: the harness alone): instructions per tick are the difference of
two such runs, whatever the load.
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import orjson  # noqa: E402

from cuv_hil.log import recorder as new_recorder  # noqa: E402
from cuv_hil.log.packed import PackedFormat  # noqa: E402

_HOT = ("stage", "append_many", "append")


class ReplayClock:
    def __init__(self) -> None:
        self.t_ns = 0

    def now_ns(self) -> int:
        return self.t_ns


def capture(seconds: float) -> dict:
    """The hot-path calls of a real run (and its channels), recorded by wrapping the methods."""
    from cuv_hil.config import with_overrides
    from cuv_hil.launch import run_single_process
    from cuv_hil.system import load_run_config

    calls: list[tuple[str, int, tuple]] = []
    channels: dict = {}
    cls = new_recorder.Recorder
    originals = {name: getattr(cls, name) for name in (*_HOT, "close")}

    def wrap(name):
        method = originals[name]

        def hot(self, *args):
            copied = ([tuple(r) for r in args[0]],) if name == "append_many" else args
            calls.append((name, self._clock.now_ns(), copied))
            return method(self, *args)

        return hot

    def close(self):
        channels.update({cid: (c.topic, c.message_encoding, c.metadata, self._writer._schemas.get(c.schema_id))
                         for cid, c in self._writer._channels.items()})
        return originals["close"](self)

    for name in _HOT:
        setattr(cls, name, wrap(name))
    cls.close = close
    try:
        config = with_overrides(load_run_config(), {"duration_s": seconds})
        with tempfile.TemporaryDirectory() as tmp:
            result = run_single_process(config, should_stop=lambda: False, log_path=f"{tmp}/capture.mcap")
        if not result["ok"]:
            raise SystemExit(f"the capture run failed: {result['failed']}")
    finally:
        for name, method in originals.items():
            setattr(cls, name, method)
    return {"calls": calls, "channels": channels, "ticks": len({t for _, t, _ in calls})}


def load_revision(rev: str, into: Path):
    """The recorder module of ``rev``, importing that revision's segment writer."""
    for name in ("recorder", "segment_writer"):
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:cuv_hil/log/{name}.py"],
                              check=True, capture_output=True, text=True).stdout
        text = text.replace("from cuv_hil.log.segment_writer import", "from rev_segment_writer import")
        (into / f"rev_{name}.py").write_text(text)
    sys.path.insert(0, str(into))
    spec = importlib.util.spec_from_file_location("rev_recorder", into / "rev_recorder.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["rev_recorder"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def build(module, path: str, captured: dict):
    clock = ReplayClock()
    rec = module.Recorder(path, metadata={"segment": "bench"}, clock=clock, overwrite=True, finalize=False)
    for cid in sorted(captured["channels"]):
        topic, encoding, meta, schema = captured["channels"][cid]
        json_schema = orjson.loads(schema.data) if schema is not None else None
        if encoding == new_recorder.COMPACT_LINK_ENCODING:
            got = rec.link_channel(topic, protocol=meta["protocol"], link=meta["link"], direction=meta["direction"],
                                   payload=meta["payload"])
        elif encoding == new_recorder.PACKED_ENCODING:
            got = rec.packed_channel(topic, schema.name, json_schema, PackedFormat.from_metadata(meta["layouts"]).layouts)
        else:
            rec.channel(topic, schema.name, json_schema)
            got = rec._channels[topic].id
        if got != cid:
            raise SystemExit(f"channel {topic}: id {got}, the capture had {cid}")
    return rec, clock


def replay(module, path: str, captured: dict) -> tuple[float, float, int]:
    """(wall us per tick, CPU us per tick, records written) of one replay."""
    rec, clock = build(module, path, captured)
    methods = {name: getattr(rec, name) for name in _HOT} if module is not None else None
    calls = captured["calls"]
    gc.collect()
    c0, t0 = time.process_time(), time.perf_counter()
    for name, now_ns, args in calls:
        clock.t_ns = now_ns
        methods[name](*args)
    rec.flush()
    t1, c1 = time.perf_counter(), time.process_time()
    stats = rec.close()
    ticks = captured["ticks"]
    return (t1 - t0) / ticks * 1e6, (c1 - c0) / ticks * 1e6, sum(stats.written.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--against", default="HEAD", help="git revision of the old recorder (default HEAD)")
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds of the captured run")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved old/new replays")
    parser.add_argument("--callgrind", choices=("new", "old", "none"), help="one replay (or the harness alone) for callgrind")
    args = parser.parse_args()
    captured = capture(args.seconds)
    records = sum(len(a[0]) if n == "append_many" else 1 for n, _, a in captured["calls"])
    with tempfile.TemporaryDirectory() as tmp:
        old = load_revision(args.against, Path(tmp))
        if args.callgrind:
            module = {"new": new_recorder, "old": old, "none": new_recorder}[args.callgrind]
            if args.callgrind == "none":
                captured = {**captured, "calls": []}
            replay(module, f"{tmp}/one.mcap", captured)
            return
        print(f"{captured['ticks']} ticks, {records} records ({records / captured['ticks']:.2f} a tick); "
              f"load {os.getloadavg()[0]:.1f}")
        results: dict[str, list] = {"old": [], "new": []}
        for i in range(args.rounds):
            for label, module in (("old", old), ("new", new_recorder)):
                results[label].append(replay(module, f"{tmp}/{label}{i}.mcap", captured))
        print(f"load {os.getloadavg()[0]:.1f}")
        for label, rows in results.items():
            wall = statistics.median(r[0] for r in rows)
            cpu = statistics.median(r[1] for r in rows)
            print(f"{label} ({args.against if label == 'old' else 'this tree'}): {cpu:.2f} us CPU a tick, "
                  f"{wall:.2f} us wall (medians of {args.rounds}); {rows[0][2]} records written")
        ratio = statistics.median(r[1] for r in results["new"]) / statistics.median(r[1] for r in results["old"])
        print(f"new / old CPU: {ratio:.3f}")


if __name__ == "__main__":
    main()
