"""The replay's topics of a flight log, decoded into compact columns, here or in a child process.

A 10-minute flight holds 750 000 messages of the four topics replay reads. Decoding them
costs about as much as the replay's loop, so ``replay`` has a forked child decode them
(:class:`ReaderChild`, forked before the autopilot is imported and built, so its index pass
overlaps that) while the loop runs on the other core: the child streams the datagrams the
autopilot received in frames of doubling size, which a thread of the parent takes off the
pipe as they come, and ships the answers, estimates, thrusts and truth at the end as arrays
(:class:`Track`), which the comparison reads with numpy. :func:`decode` is the one decoder;
``read_flight`` runs it in-process.

The child is bounded: it reads one file and ends; the parent kills and reaps it on any
error or Ctrl-C (:meth:`ReaderChild.close`), and a child whose parent died ends at its next
write (the pipe is broken). It never writes to stdout or stderr: a fork taken while another
thread (the progress bar's) holds their locks would hang there.
"""

from __future__ import annotations

import binascii
import json
import os
import pickle
import queue
import signal
import struct
import threading
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from itertools import chain

import numpy as np
import orjson

from cuv_hil.errors import UserError
from cuv_hil.log import FlightLog, open_log
from cuv_hil.log.errors import DamagedLogError, ForeignLogError, LogFormatError
from cuv_hil.log.expand import is_compact, link_message

HIL_TOPIC = "/autopilot/link/hil"
#: what replay reads of a log: the input and answers, the estimates, the thrusts, the truth
REPLAY_TOPICS = (HIL_TOPIC, "/autopilot/estimate", "/autopilot/output", "/plant/truth")
_HIL, _ESTIMATE, _OUTPUT, _TRUTH = range(4)
_SEGMENTS = ("autopilot", "single-process")  # the segments whose metadata carries the autopilot's config

#: datagrams in the child's first frame (a chunk holds ~340), doubling per frame up to the last:
#: the loop starts soon, and on a busy host few hand-overs (each may wait for a time slice)
_FIRST_BATCH, _LAST_BATCH = 256, 16384
_PIPE_BYTES = 1 << 20  # what the child may write before the parent's thread reads (Linux's default: 64 KiB)
_F_SETPIPE_SZ = 1031


@dataclass(eq=False)
class Track:
    """Samples keyed by simulated time, in log order: ``t_ns[i]`` and ``rows[i]`` (a tuple of floats).

    Arrays when they can be (int64 times, a float64 matrix); lists otherwise (rows of unequal
    length, times past int64): the comparison then takes its general, per-sample path."""

    t_ns: np.ndarray | list = field(default_factory=list)
    rows: np.ndarray | list = field(default_factory=list)

    @classmethod
    def of(cls, times: list[int], rows: list) -> "Track":
        width = len(rows[0]) if rows else 0
        try:
            if len(rows) != len(times) or any(len(r) != width for r in rows):
                raise ValueError("rows of unequal length")
            t = np.array(times, dtype=np.int64)
            # flat, then shaped: np.array of a list of tuples costs ~5x more
            r = np.fromiter(chain.from_iterable(rows), dtype=np.float64, count=len(rows) * width).reshape(len(rows), width)
        except (ValueError, TypeError, OverflowError):
            return cls(list(times), [tuple(x) for x in rows])
        return cls(t, r)

    def __len__(self) -> int:
        return len(self.t_ns)

    def lists(self) -> tuple[list[int], list[tuple]]:
        times = self.t_ns.tolist() if isinstance(self.t_ns, np.ndarray) else list(self.t_ns)
        rows = self.rows.tolist() if isinstance(self.rows, np.ndarray) else self.rows
        return times, list(map(tuple, rows))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Track) and self.lists() == other.lists()

    def as_dict(self) -> dict[int, tuple]:
        """time -> row, as a dict keeps them (a repeated time: its last row, at its first place)."""
        return dict(zip(*self.lists()))

    def regular(self) -> bool:
        """Arrays, times strictly increasing, no NaN: what the comparison's array path assumes."""
        if not (isinstance(self.t_ns, np.ndarray) and isinstance(self.rows, np.ndarray)):
            return False
        return bool((np.diff(self.t_ns) > 0).all()) and not bool(np.isnan(self.rows).any())


@dataclass
class Columns:
    """What the comparison needs of a log, decoded: the answers and the three tracks."""

    tx: list[bytes] = field(default_factory=list)
    estimates: Track = field(default_factory=Track)  # north, east, heading
    thrusts: Track = field(default_factory=Track)  # six thrusts (N)
    truth: Track = field(default_factory=Track)  # north, east, heading
    damage: str | None = None
    decoded: int = 0  # messages of the four topics
    logged_figures: tuple | None = None  # the comparison's logged side (``replay.logged_figures``), from the child


def check_replayable(log: FlightLog) -> list[str]:
    """The replay's topics this log has; a one-line error if it has nothing to replay or a foreign encoding."""
    topics = {c.topic for c in log.channels.values()}
    if HIL_TOPIC not in topics:
        raise UserError(f"{log.path}: no {HIL_TOPIC} topic (the autopilot's HIL link bytes): nothing to replay")
    wanted = [t for t in REPLAY_TOPICS if t in topics]
    for channel in log.channels.values():
        if channel.topic in wanted and channel.message_encoding != "json" and not is_compact(channel):
            raise UserError(f"{log.path}: topic {channel.topic!r} is encoded as {channel.message_encoding!r}, not json")
    return wanted


def topic_total(log: FlightLog, topics: list[str] | tuple[str, ...]) -> int:
    return sum(t.count for t in log.summary().topics if t.topic in topics)


RxSink = Callable[[list[int], list[bytes], int, int], None]  # (times, datagrams, messages decoded, answers read so far)


def decode(log: FlightLog, wanted: list[str], on_rx: RxSink) -> Columns:
    """Decode the replay's topics in log order; the received datagrams go to ``on_rx`` as they are
    read, a run at a time, the rest comes back. A damaged log: what is readable (``damage`` says why)."""
    kinds = {cid: REPLAY_TOPICS.index(ch.topic) for cid, ch in log.channels.items() if ch.topic in wanted}
    compact = {cid: ch for cid, ch in log.channels.items() if cid in kinds and ch.message_encoding != "json"}
    loads, b64decode = orjson.loads, binascii.a2b_base64  # base64.b64decode's checks cost more than the decoding
    tx: list[bytes] = []
    est_t: list[int] = []
    est_rows: list[tuple] = []
    thr_t: list[int] = []
    thr_rows: list = []
    tru_t: list[int] = []
    tru_rows: list[tuple] = []
    done = 0
    for ids, times, datas in log.message_runs(wanted, allow_damaged=True):
        rx_t: list[int] = []
        rx_d: list[bytes] = []
        for cid, t_ns, data in zip(ids, times, datas):
            kind = kinds[cid]
            try:
                d = loads(data) if cid not in compact else link_message(compact[cid], data)
                if kind == _HIL:
                    raw = b64decode(d["data"])
                    if d["direction"] == "rx":
                        rx_t.append(t_ns)
                        rx_d.append(raw)
                    else:
                        tx.append(raw)
                elif kind == _ESTIMATE:
                    est_t.append(t_ns)
                    est_rows.append((d["north_m"], d["east_m"], d["heading_rad"]))
                elif kind == _OUTPUT:
                    thr_t.append(t_ns)
                    thr_rows.append(d["thrust_n"])
                else:
                    eta = d["eta"]
                    tru_t.append(t_ns)
                    tru_rows.append((eta[0], eta[1], eta[5]))
            except (ValueError, struct.error) as exc:  # orjson's and base64's errors are ValueErrors
                topic = REPLAY_TOPICS[kind]
                raise DamagedLogError(f"{log.path}: a message on {topic!r} at t={t_ns} ns does not decode: {exc}", offset=-1) from exc
            except (KeyError, IndexError, TypeError) as exc:
                topic = REPLAY_TOPICS[kind]
                raise DamagedLogError(f"{log.path}: a message on {topic!r} at t={t_ns} ns lacks a field replay reads: {exc!r}",
                                      offset=-1) from exc
        done += len(ids)
        on_rx(rx_t, rx_d, done, len(tx))
    error = log.damage_error()
    return Columns(tx, Track.of(est_t, est_rows), Track.of(thr_t, thr_rows), Track.of(tru_t, tru_rows),
                   None if error is None else str(error), done)


# ----------------------------------------------------------------------------- the child


class ReaderChild:
    """The log of ``path`` opened and decoded in a forked child, streamed back.

    :meth:`index` waits for what the index pass gave (the logged config, the message totals;
    the log's errors are raised here), :meth:`batches` yields the received datagrams as they
    come and sets ``columns`` at the end. Forked first, before the caller imports and builds
    the autopilot, so the index pass overlaps that too. Use it as a context manager: leaving
    it kills and reaps the child, whatever happened."""

    def __init__(self, path: str | os.PathLike) -> None:
        read_fd, write_fd = os.pipe()
        try:
            import fcntl

            fcntl.fcntl(write_fd, _F_SETPIPE_SZ, _PIPE_BYTES)
        except OSError:  # a smaller pipe only makes the child wait for the parent's thread more often
            pass
        pid = os.fork()
        if pid == 0:  # the child: read, write, end, never return into the caller's code
            status = 1
            try:
                os.close(read_fd)
                signal.signal(signal.SIGINT, signal.SIG_DFL)  # Ctrl-C ends it at once, with the parent
                _child(path, os.fdopen(write_fd, "wb"))
                status = 0
            except BaseException:  # noqa: BLE001 - nothing may escape a forked child (the parent reports)
                pass
            finally:
                os._exit(status)
        os.close(write_fd)
        self.pid: int | None = pid
        self._pipe = os.fdopen(read_fd, "rb")
        self._frames: queue.SimpleQueue = queue.SimpleQueue()
        # a thread empties the pipe as it fills: the child never waits for the parent's loop
        self._thread = threading.Thread(target=self._drain, name="replay-log-reader", daemon=True)
        self.columns: Columns | None = None
        self.decoded = 0  # messages the child had decoded when it sent what was read last
        self.hil_read = 0  # HIL messages (both directions) read up to the last datagram sent
        try:
            self._thread.start()
        except BaseException:
            self.close()
            raise

    def index(self, progress: Callable[[int, int], None] | None = None) -> tuple[dict | None, int, int]:
        """(the logged config, messages of the replay's topics, of the HIL topic); ``progress``: the index pass's bytes."""
        while True:
            frame = self._next()
            if frame[0] == "reading":
                if progress is not None:
                    progress(frame[1], frame[2])
            elif frame[0] == "index":
                return frame[1], frame[2], frame[3]
            else:
                raise RuntimeError(f"the replay's log reader sent {frame[0]!r} before the index")

    def batches(self) -> Iterator[tuple[list[int], list[bytes]]]:
        """(times, datagrams) in log order, until the child is done (then ``columns`` is set)."""
        while True:
            frame = self._next()
            if frame[0] == "rx":
                _, times, datas, self.decoded, self.hil_read = frame
                yield times, datas
            elif frame[0] == "done":
                self.columns = frame[1]
                self.decoded = self.columns.decoded
                return
            else:
                raise RuntimeError(f"the replay's log reader sent {frame[0]!r} while streaming")

    def _next(self) -> tuple:
        frame = self._frames.get()
        if frame[0] == "error":  # the log's own error, as the reader raised it in the child
            _, kind, message, offset = frame
            if kind == "damaged":
                raise DamagedLogError(message, offset=offset)
            raise {"format": LogFormatError, "foreign": ForeignLogError}.get(kind, UserError)(message)
        if frame[0] == "bug":
            raise RuntimeError(f"the replay's log reader failed:\n{frame[1]}")
        return frame

    def _drain(self) -> None:
        try:
            while True:
                frame = self._receive()
                self._frames.put(frame)
                if frame[0] not in ("rx", "reading", "index"):
                    return
        except Exception as exc:  # noqa: BLE001 - the caller raises it
            self._frames.put(("bug", str(exc)))

    def _receive(self) -> tuple:
        head = self._pipe.read(8)
        if len(head) < 8:
            raise RuntimeError(f"the replay's log reader (pid {self.pid}) ended without finishing")
        (n,) = struct.unpack("<Q", head)
        body = self._pipe.read(n)
        if len(body) < n:
            raise RuntimeError(f"the replay's log reader (pid {self.pid}) ended in the middle of a frame")
        return pickle.loads(body)

    def close(self) -> None:
        if self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)  # done already (a zombie) or not: it ends now
            except ProcessLookupError:
                pass
            os.waitpid(self.pid, 0)
            self.pid = None
        if self._thread.is_alive():
            self._thread.join(timeout=10.0)  # the pipe's writer is gone: the thread's read ends
        self._pipe.close()

    def __enter__(self) -> "ReaderChild":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def logged_config(log: FlightLog) -> dict | None:
    """The run config the autopilot's (or the single process's) segment logged, if any."""
    config = None
    for name, meta in log.metadata:
        if name == "cuv-hil" and meta.get("segment") in _SEGMENTS and "config" in meta:
            config = json.loads(meta["config"])
    return config


def _child(path: str | os.PathLike, pipe) -> None:
    def send(frame: tuple) -> None:
        body = pickle.dumps(frame, protocol=pickle.HIGHEST_PROTOCOL)
        pipe.write(struct.pack("<Q", len(body)))
        pipe.write(body)
        pipe.flush()  # a buffered writer: a write the kernel takes in parts is finished here

    pending_t: list[int] = []
    pending_d: list[bytes] = []
    rx = [0]
    batch = [_FIRST_BATCH]

    def on_rx(times: list[int], datas: list[bytes], done: int, answers: int) -> None:
        pending_t.extend(times)
        pending_d.extend(datas)
        rx[0] += len(times)
        if len(pending_t) >= batch[0]:
            batch[0] = min(_LAST_BATCH, 2 * batch[0])
            send(("rx", pending_t[:], pending_d[:], done, rx[0] + answers))
            pending_t.clear()
            pending_d.clear()

    try:
        log = open_log(path, lambda done, total: send(("reading", done, total)), check_chunks=False)
        wanted = check_replayable(log)
        send(("index", logged_config(log), topic_total(log, wanted), topic_total(log, [HIL_TOPIC])))
        columns = decode(log, wanted, on_rx)
    except (BrokenPipeError, ConnectionResetError):
        return  # the parent is gone
    except DamagedLogError as exc:
        send(("error", "damaged", str(exc), exc.offset))
        return
    except UserError as exc:
        kind = "format" if isinstance(exc, LogFormatError) else "foreign" if isinstance(exc, ForeignLogError) else "user"
        send(("error", kind, str(exc), None))
        return
    except Exception:  # noqa: BLE001 - a bug: the parent raises it with this traceback
        send(("bug", traceback.format_exc()))
        return
    if pending_t:
        send(("rx", pending_t, pending_d, columns.decoded, rx[0] + len(columns.tx)))
    # the loop has every datagram now: the comparison's logged side is done here, while it runs on
    from cuv_hil.mission.replay import logged_figures  # (loaded already: replay forked this child)

    try:
        columns.logged_figures = logged_figures(columns)
    except Exception:  # noqa: BLE001 - the parent computes them itself
        columns.logged_figures = None
    send(("done", columns))
