"""MAVLink FTP payload codec against the spec's byte layout, and the client's retries and NAKs.

The client runs against a small in-process server that follows ArduPilot's GCS_FTP.cpp rules
(reply seq = request seq + 1, a repeated request gets the last reply again, path size without NUL,
NAK data[0] = error code) and loses chosen packets, over pymavlink's real FILE_TRANSFER_PROTOCOL codec.
"""
from __future__ import annotations

import struct
import zlib

import pytest

from heliflight.bridge import mavftp as F
from heliflight.bridge.link import mavlink


def test_header_layout_matches_the_spec_byte_offsets():
    p = F.Packet(seq=0x1234, session=7, opcode=F.Op.WRITE_FILE, size=3, req_opcode=F.Op.NONE,
                 burst_complete=True, offset=0xA1B2C3D4, data=b"abc")
    raw = F.encode(p)
    assert len(raw) == 251
    assert raw[0:2] == b"\x34\x12"  # seq_number, little endian
    assert raw[2] == 7 and raw[3] == 7 and raw[4] == 3  # session, opcode (WriteFile = 7), size
    assert raw[5] == 0 and raw[6] == 1 and raw[7] == 0  # req_opcode, burst_complete, padding
    assert raw[8:12] == b"\xd4\xc3\xb2\xa1"  # offset, little endian
    assert raw[12:15] == b"abc" and raw[15:] == bytes(236)
    assert F.decode(raw) == p


def test_opcodes_and_nak_codes_are_the_spec_numbers():
    assert [int(F.Op[n]) for n in ("TERMINATE_SESSION", "RESET_SESSIONS", "LIST_DIRECTORY", "CREATE_FILE",
                                   "WRITE_FILE", "REMOVE_FILE", "CREATE_DIRECTORY", "CALC_FILE_CRC32",
                                   "ACK", "NAK")] == [1, 2, 3, 6, 7, 8, 9, 14, 128, 129]
    assert [int(F.NakCode[n]) for n in ("FAIL", "FAIL_ERRNO", "INVALID_DATA_SIZE", "INVALID_SESSION",
                                        "EOF", "FILE_EXISTS", "FILE_NOT_FOUND")] == [1, 2, 3, 4, 6, 8, 10]


def test_decode_pads_a_mavlink2_truncated_payload_and_cuts_data_at_size():
    raw = F.encode(F.Packet(5, 0, F.Op.ACK, 4, F.Op.CALC_FILE_CRC32, False, 0, b"\x01\x02\x00\x00"))
    trunc = raw.rstrip(b"\x00")  # what MAVLink 2 puts on the wire
    p = F.decode(trunc)
    assert p.data == b"\x01\x02\x00\x00" and p.req_opcode == F.Op.CALC_FILE_CRC32


def test_nak_reasons_are_words_and_errno_is_kept():
    nak = F.decode(F.encode(F.Packet(1, 0, F.Op.NAK, 1, F.Op.CREATE_FILE, False, 0, bytes([10]))))
    assert F.nak_reason(nak) == "no such file or directory"
    nak = F.decode(F.encode(F.Packet(1, 0, F.Op.NAK, 2, F.Op.CREATE_FILE, False, 0, bytes([2, 28]))))
    assert F.nak_reason(nak) == "file system error (errno 28)"


def test_crc32_is_ardupilots_crc_crc32_with_zero_seed():
    # AP_Math crc_crc32(0, ...): table CRC, reflected 0xEDB88320, no pre/post inversion
    def reference(data: bytes) -> int:
        crc = 0
        for b in data:
            crc ^= b
            for _ in range(8):
                crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
        return crc

    for data in (b"", b"123456789", bytes(range(256)) * 3 + b"hello"):
        assert F.crc32_ardupilot(data) == reference(data)
    assert F.crc32_ardupilot(bytes(range(256)) * 3 + b"hello") == 0x61A92693  # CalcFileCRC32 of the firmware
    assert F.crc32_ardupilot(b"123456789") != zlib.crc32(b"123456789")


def test_listing_parses_files_with_sizes_and_directories():
    data = b"Ftest.bin\t773\x00D.\x00D..\x00Fa.lua\t12\x00"
    assert F.parse_listing(data) == [("F", "test.bin", 773), ("D", ".", 0), ("D", "..", 0), ("F", "a.lua", 12)]


class FakeServer:
    """ArduPilot-like FTP server over pymavlink's FILE_TRANSFER_PROTOCOL encoding; ``lose`` = indices
    of incoming requests (counted from 0) to drop, ``lose_replies`` = replies to drop."""

    def __init__(self, lose=(), lose_replies=()):
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.files: dict[str, bytes] = {}
        self.dirs = {"", "scripts"}
        self.lose, self.lose_replies = set(lose), set(lose_replies)
        self.n_in = self.n_out = 0
        self.last_reply: F.Packet | None = None
        self.open_path: str | None = None
        self.outbox: list[bytes] = []
        self.executed = 0

    def send(self, payload: bytes) -> None:
        # through the real codec: pack as the message, parse back, as on a wire
        msg = self.mav.file_transfer_protocol_encode(0, 1, 1, payload)
        buf = msg.pack(self.mav)
        parsed = mavlink.MAVLink(None).parse_char(buf)
        req = F.decode(bytes(parsed.payload))
        i = self.n_in
        self.n_in += 1
        if i in self.lose:
            return
        if self.last_reply is not None and req.seq + 1 == self.last_reply.seq:
            self._reply(self.last_reply)
            return
        self.executed += 1
        self._reply(self._execute(req))

    def _reply(self, rep: F.Packet) -> None:
        self.last_reply = rep
        j = self.n_out
        self.n_out += 1
        if j not in self.lose_replies:
            self.outbox.append(F.encode(rep).rstrip(b"\x00"))

    def receive(self, timeout_s: float):
        return self.outbox.pop(0) if self.outbox else None

    def _execute(self, req: F.Packet) -> F.Packet:
        path = req.data[:req.size].decode(errors="replace")

        def ack(data=b"", offset=0):
            return F.Packet(req.seq + 1, req.session, F.Op.ACK, len(data), req.opcode, False, offset, data)

        def nak(code):
            return F.Packet(req.seq + 1, req.session, F.Op.NAK, 1, req.opcode, False, 0, bytes([code]))

        op = req.opcode
        if op in (F.Op.CREATE_FILE, F.Op.CREATE_DIRECTORY, F.Op.REMOVE_FILE, F.Op.CALC_FILE_CRC32, F.Op.LIST_DIRECTORY):
            if req.size == 0 or len(path) != req.size:
                return nak(F.NakCode.INVALID_DATA_SIZE)
        parent = path.rsplit("/", 1)[0] if "/" in path else ""
        if op == F.Op.CREATE_DIRECTORY:
            if path in self.dirs:
                return nak(F.NakCode.FILE_EXISTS)
            self.dirs.add(path)
            return ack()
        if op == F.Op.CREATE_FILE:
            if parent not in self.dirs:
                return nak(F.NakCode.FILE_NOT_FOUND)
            self.files[path] = b""
            self.open_path = path
            return ack()
        if op == F.Op.WRITE_FILE:
            if self.open_path is None:
                return nak(F.NakCode.FILE_NOT_FOUND)
            cur = self.files[self.open_path]
            data = req.data[:req.size]
            self.files[self.open_path] = cur[:req.offset].ljust(req.offset, b"\x00") + data + cur[req.offset + len(data):]
            return ack(offset=req.offset)
        if op == F.Op.TERMINATE_SESSION:
            self.open_path = None
            return ack()
        if op == F.Op.CALC_FILE_CRC32:
            if path not in self.files:
                return nak(F.NakCode.FILE_NOT_FOUND)
            return ack(struct.pack("<I", F.crc32_ardupilot(self.files[path])))
        if op == F.Op.REMOVE_FILE:
            if path not in self.files:
                return nak(F.NakCode.FILE_NOT_FOUND)
            del self.files[path]
            return ack()
        if op == F.Op.LIST_DIRECTORY:
            if path not in self.dirs:
                return nak(F.NakCode.FILE_NOT_FOUND)
            entries = [f"F{k.rsplit('/', 1)[-1]}\t{len(v)}".encode() + b"\x00" for k, v in sorted(self.files.items())
                       if (k.rsplit("/", 1)[0] if "/" in k else "") == path]
            entries = entries[req.offset:req.offset + 2]  # two per reply: exercises the offset loop
            if not entries:
                return nak(F.NakCode.EOF)
            return ack(b"".join(entries))
        return nak(F.NakCode.UNKNOWN_COMMAND)


def client(server: FakeServer) -> F.FtpClient:
    return F.FtpClient(server.send, server.receive, reply_timeout_s=0.01, retries=3)


def test_upload_in_chunks_verifies_by_crc_and_lists():
    srv = FakeServer()
    c = client(srv)
    data = bytes((i * 7) % 251 for i in range(1000))  # 5 chunks of 239 bytes at most
    c.upload("scripts/x.lua", data)
    assert srv.files["scripts/x.lua"] == data
    assert c.crc32("scripts/x.lua") == F.crc32_ardupilot(data)
    c.upload("scripts/y.lua", b"y")
    c.upload("scripts/z.lua", b"zz")
    assert c.list_directory("scripts") == [("F", "x.lua", 1000), ("F", "y.lua", 1), ("F", "z.lua", 2)]
    c.remove_file("scripts/y.lua")
    assert "scripts/y.lua" not in srv.files
    c.create_directory("scripts")  # exists: fine by default
    assert c.resends == 0


def test_lost_requests_and_lost_replies_are_retried_without_acting_twice():
    srv = FakeServer(lose={1, 4}, lose_replies={2, 5})
    c = client(srv)
    data = bytes(range(200)) * 3
    c.upload("scripts/x.lua", data)
    assert srv.files["scripts/x.lua"] == data
    assert c.resends == 4
    # each operation ran once on the server: CreateFile, 3 WriteFile, TerminateSession
    assert srv.executed == 5


def test_nak_becomes_a_clear_error_with_operation_path_and_reason():
    srv = FakeServer()
    c = client(srv)
    with pytest.raises(F.FtpError, match=r"CREATE_FILE 'nodir/x.lua': no such file or directory"):
        c.upload("nodir/x.lua", b"x")
    with pytest.raises(F.FtpError, match="file or directory exists"):
        c.create_directory("scripts", exist_ok=False)
    with pytest.raises(F.FtpError, match="must be 1..238 bytes"):
        c.crc32("")


def test_a_silent_autopilot_gives_up_after_bounded_retries():
    c = F.FtpClient(lambda p: None, lambda t: None, reply_timeout_s=0.01, retries=2)
    with pytest.raises(F.FtpError, match="no reply after 3 attempts"):
        c.crc32("scripts/x.lua")
