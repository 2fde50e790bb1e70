"""MAVLink FTP, answered with a NAK: we serve no files. MAVProxy tries FTP for the
parameter list first and falls back to PARAM_REQUEST_LIST on a NAK (silence would
cost it a timeout)."""

from __future__ import annotations

from cuv_hil.mavlink.gcs.dialect import Message, mavlink

OP_NAK = 129
OP_OPEN_FILE_RO = 4
ERR_UNKNOWN_COMMAND = 7
ERR_FILE_NOT_FOUND = 10


def nak(request: Message) -> Message:
    payload = bytes(request.payload)
    seq = int.from_bytes(payload[0:2], "little")
    session, opcode = payload[2], payload[3]
    error = ERR_FILE_NOT_FOUND if opcode == OP_OPEN_FILE_RO else ERR_UNKNOWN_COMMAND
    header = ((seq + 1) & 0xFFFF).to_bytes(2, "little") + bytes([session, OP_NAK, 1, opcode, 0, 0]) + bytes(4)
    data = header + bytes([error])
    return mavlink.MAVLink_file_transfer_protocol_message(
        0, request.get_srcSystem(), request.get_srcComponent(), list(data + bytes(251 - len(data)))
    )


class FtpService:
    def __init__(self) -> None:
        self.naks = 0

    def handle(self, msg: Message, now_ns: int) -> list[Message]:
        if msg.get_type() != "FILE_TRANSFER_PROTOCOL":
            return []
        self.naks += 1
        return [nak(msg)]

    def poll(self, now_ns: int) -> list[Message]:
        return []
