"""Shared plumbing of the atheris harnesses in tools/fuzz/ (one per target).

``main(name, test_one_input)`` runs libFuzzer over ``test_one_input(data: bytes)``
with the seed corpus ``tests/fuzz_corpus/<name>/``: libFuzzer writes the inputs it
finds interesting into the first corpus directory, so a run reads the seeds from
there but writes into ``runs/fuzz/<name>/corpus`` (crash inputs into
``runs/fuzz/<name>/``), never into the committed seeds. Any libFuzzer flag passes
through (``-atheris_runs=N``, ``-max_total_time=S``, ``-timeout=S``); a corpus
directory given on the command line replaces the defaults.

Inputs of the MAVLink targets are datagrams (``datagrams``) whose frames get their
checksums fixed (``fix_checksums``) before they are sent, so mutations reach the
handlers and not only the parser's CRC check.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable

import atheris

ROOT = Path(__file__).resolve().parents[2]
CORPUS = ROOT / "tests" / "fuzz_corpus"
INSTRUMENTED = ["cuv_hil"]  # coverage of our code only: instrumenting pymavlink's dialect (30k lines) costs a minute of start-up on a busy host


def corpus_dir(name: str) -> Path:
    return CORPUS / name


def main(name: str, test_one_input: Callable[[bytes], None]) -> None:
    argv = list(sys.argv)
    work = ROOT / "runs" / "fuzz" / name
    if not any(a.startswith("-artifact_prefix=") for a in argv[1:]):
        work.mkdir(parents=True, exist_ok=True)
        argv.append(f"-artifact_prefix={work}/")
    if not [a for a in argv[1:] if not a.startswith("-")]:
        (work / "corpus").mkdir(parents=True, exist_ok=True)
        argv += [str(work / "corpus"), str(corpus_dir(name))]
    atheris.Setup(argv, test_one_input)
    atheris.Fuzz()


def datagrams(data: bytes) -> tuple[int, list[bytes]]:
    """An input → (its first byte, the datagrams after it, each a 2-byte little-endian length + bytes).

    The seed corpora are real traffic in this form (``make_corpus.py``); the first
    byte is the harness's own switches (which it documents).
    """
    if not data:
        return 0, []
    out = []
    pos = 1
    while pos + 2 <= len(data):
        n = int.from_bytes(data[pos : pos + 2], "little")
        out.append(data[pos + 2 : pos + 2 + n])
        pos += 2 + n
    return data[0], out


def pack_datagrams(flags: int, items: list[bytes]) -> bytes:
    return bytes((flags,)) + b"".join(len(d).to_bytes(2, "little") + d for d in items)


def fix_checksums(datagram: bytes) -> bytes:
    """Every complete MAVLink 2 frame in ``datagram`` with its checksum made right.

    Random bytes almost never pass the X.25 check, so without this the fuzzer would
    only reach the parser's reject path, never the handlers behind it. Frames of ids
    the dialect does not know, and bytes between frames, are left as they are.
    """
    from pymavlink.dialects.v20 import common as mavlink2
    from pymavlink.generator.mavcrc import x25crc

    buf = bytearray(datagram)
    pos = 0
    while pos + 12 <= len(buf):
        if buf[pos] != 0xFD:
            pos += 1
            continue
        n = buf[pos + 1]
        end = pos + 10 + n + 2 + (13 if buf[pos + 2] & 1 else 0)
        msg_id = int.from_bytes(buf[pos + 7 : pos + 10], "little")
        cls = mavlink2.mavlink_map.get(msg_id)
        if end > len(buf) or cls is None:
            pos += 1
            continue
        crc = x25crc(bytes(buf[pos + 1 : pos + 10 + n]))
        crc.accumulate(bytes((cls.crc_extra,)))
        buf[pos + 10 + n : pos + 12 + n] = crc.crc.to_bytes(2, "little")
        pos = end
    return bytes(buf)


def check_fast_codec(datagram: bytes) -> None:
    """Property of the HIL link's fast codec: a datagram it takes, it parses as pymavlink does.

    ``cuv_hil.mavlink.codec`` answers ``None`` for anything but whole good hot frames (then
    the link hands the datagram to pymavlink); for the rest its message objects must equal
    pymavlink's, attribute for attribute (NaN and -0.0 told apart by ``repr``).
    """
    from pymavlink.dialects.v20 import common as mavlink2
    from cuv_hil.mavlink.codec import FrameCodec

    fast = FrameCodec(mavlink2.MAVLink(None)).parse(datagram)
    if fast is None:
        return
    reference = mavlink2.MAVLink(None)
    reference.robust_parsing = True
    expected = reference.parse_buffer(datagram) or []

    def attributes(msg) -> tuple:
        fields = {k: v for k, v in vars(msg).items() if k != "_header"}
        return type(msg), vars(msg._header), repr(sorted(fields.items()))

    if [attributes(m) for m in fast] != [attributes(m) for m in expected]:
        raise AssertionError(f"fast codec and pymavlink disagree on {datagram.hex()}")
    check_link_codec(datagram, expected)


def check_link_codec(datagram: bytes, expected: list) -> None:
    """The same property for the codec as a link sets it up (``Link``: lazy messages whose fields
    are decoded at their first read, HIL_SENSOR as its wire tuple), every field read; and with the
    truth unread (``set_unread``, the autopilot's), the other messages, the truth only counted."""
    from pymavlink.dialects.v20 import common as mavlink2
    from cuv_hil.mavlink.codec import LAZY_MESSAGE_IDS, TUPLE_MESSAGE_IDS, FrameCodec

    def read(msg) -> tuple:  # what a reader of the message can see, every field through its attribute
        fields = [(name, getattr(msg, name)) for name in msg.get_fieldnames()]
        return type(msg), msg.get_type(), vars(msg._header), bytes(msg.get_msgbuf()), repr(fields)

    def link_codec() -> FrameCodec:
        return FrameCodec(mavlink2.MAVLink(None), lazy_ids=LAZY_MESSAGE_IDS, lazy_rest=True, tuple_ids=TUPLE_MESSAGE_IDS)

    lazy = link_codec().parse(datagram)
    if lazy is None or [read(m) for m in lazy] != [read(m) for m in expected]:
        raise AssertionError(f"the link's lazy codec and pymavlink disagree on {datagram.hex()}")
    skipping = link_codec()
    truth = mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
    skipping.set_unread([truth])
    kept = skipping.parse(datagram, True)
    others = [m for m in expected if m.get_msgId() != truth]
    if kept is None or [read(m) for m in kept] != [read(m) for m in others] \
            or len(skipping.skipped) != len(expected) - len(others):
        raise AssertionError(f"the link's codec with the truth unread and pymavlink disagree on {datagram.hex()}")
