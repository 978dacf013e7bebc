"""A lean MCAP writer and a linear MCAP scanner for the run logs.

Why not ``mcap.writer.Writer``: its ``add_message`` costs about 10 us of Python per message
on the reference VM (record objects, a BytesIO chunk builder, per-message index updates),
which for the ~1000 Foxglove-facing messages per simulated second is a millisecond of the
writer thread's GIL time every 100 ms.  Here the Message records of a chunk (one tick block
and the messages derived from it) come built (``twin.log._kernels.block_records``), and the
chunk is compressed in one ``zstandard`` call and written with its message indexes in one
``os.writev``, so it reaches the OS complete or not at all from this process's side.  The
records follow the MCAP specification (https://mcap.dev/spec); the summary (schemas,
channels, statistics, chunk and metadata indexes, summary offsets) makes the file indexed
for Foxglove and ``mcap``'s seeking reader, and ``tests/test_log.py`` reads every file
with ``mcap``'s own readers too.

The scanner reads a file front to back without the summary, so a file cut anywhere (a killed
writer) reads up to its last complete record; chunks are CRC-checked, and so are the data
section (its DataEnd record) and the summary (the footer) of a finished file.  It tells a cut
file (``Scan.truncated``) from a damaged one (``Scan.corrupt``: a chunk failing its CRC, bytes
that are no record), and reads neither past the damage nor anything it cannot check.
"""

from __future__ import annotations

import mmap
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zstandard

__all__ = ["MAGIC", "Channel", "McapWriter", "Scan", "scan"]

MAGIC = b"\x89MCAP0\r\n"

# opcodes (spec "Records")
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX = 1, 2, 3, 4, 5, 6, 7, 8
STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F

_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<BQHIQQ")  # record header + channel, sequence, log time, publish time
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


def _str(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b)) + b


def _map(d: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in d.items())
    return _U32.pack(len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return _REC.pack(op, len(body)) + body


class McapWriter:
    """Writes one MCAP file; every method writes complete records straight to the OS.

    Not thread-safe: one thread writes (the log's writer thread, or the caller before it
    starts).  Writes go to the file descriptor without a Python buffer, so whatever a method
    wrote is in the OS when it returns (no fsync).
    """

    def __init__(self, path: Path, *, profile: str, library: str, level: int = 3):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        self._pos = 0
        self._crc = 0  # CRC of the data section so far (from the magic on)
        self._zstd = zstandard.ZstdCompressor(level=level)
        self._schemas: list[bytes] = []  # records, repeated in the summary
        self._channels: list[bytes] = []
        self._seq: dict[int, int] = {}  # sequence numbers of messages written here
        self._channel_ids: list[int] = [0]
        self._channel_counts = np.zeros(1, dtype=np.int64)
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._t_min: int | None = None
        self._t_max = 0
        self._messages = 0
        self.finished = False
        self._write(MAGIC + _record(HEADER, _str(profile) + _str(library)))

    @property
    def position(self) -> int:
        """Bytes written so far."""
        return self._pos

    def _write(self, data: bytes, crc: bool = True) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        if crc:
            self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data)

    def _writev(self, parts: list[bytes]) -> None:
        """``parts`` in one system call (retried for whatever a short write left)."""
        total = sum(len(b) for b in parts)
        n = os.writev(self._fd, parts)
        for b in parts:
            self._crc = zlib.crc32(b, self._crc)
        self._pos += total
        if n < total:  # short write (e.g. a signal): write the rest
            rest = memoryview(b"".join(parts))[n:]
            while rest:
                rest = rest[os.write(self._fd, rest):]

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema (written at once, outside chunks); its id (1, 2, ...)."""
        sid = len(self._schemas) + 1
        rec = _record(SCHEMA, _U16.pack(sid) + _str(name) + _str(encoding)
                      + _U32.pack(len(data)) + data)
        self._schemas.append(rec)
        self._write(rec)
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str]) -> int:
        """Register a channel (written at once); its id (1, 2, ...)."""
        cid = len(self._channels) + 1
        rec = _record(CHANNEL, _U16.pack(cid) + _U16.pack(schema_id) + _str(topic)
                      + _str(message_encoding) + _map(metadata))
        self._channels.append(rec)
        self._seq[cid] = 0
        self._channel_ids.append(cid)
        self._channel_counts = np.concatenate([self._channel_counts, [0]])
        self._write(rec)
        return cid

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """A Metadata record (written at once)."""
        rec = _record(METADATA, _str(name) + _map(values))
        self._metadata_indexes.append(_record(
            METADATA_INDEX, _U64.pack(self._pos) + _U64.pack(len(rec)) + _str(name)))
        self._write(rec)

    def write_chunk(self, messages: list[tuple[int, int, bytes]]) -> None:
        """One zstd chunk of ``(channel id, log time ns, payload)`` messages (publish time =
        log time, sequence = per-channel count), then its message indexes, in one write."""
        if messages:
            self.write_records(np.empty(0, dtype=np.uint8), np.empty((3, 0), dtype=np.int64),
                               messages)

    def write_records(self, records: np.ndarray, index: np.ndarray,
                      extra: list[tuple[int, int, bytes]] = (), index_kernel=None) -> None:
        """One zstd chunk: Message ``records`` already built (uint8; ``index`` rows: channel,
        log time, offset of each) followed by the ``extra`` messages; then the message
        indexes; one write.  The sequence numbers of the built records are the caller's
        (``_kernels.block_records`` keeps them per channel); ``extra`` ones continue the
        counters of this writer.  ``index_kernel``: ``_kernels.message_indexes`` (the same
        records, built without the GIL), else they are built here."""
        if extra:  # events: rare, a few per run, so a copy of the records is fine here
            cid, t, off = (index[i].tolist() for i in range(3))
            parts = [records.tobytes()]
            pos = records.size
            for c, tn, data in extra:
                n = self._seq.get(c, 0)
                self._seq[c] = n + 1
                head = _MSG.pack(MESSAGE, 22 + len(data), c, n, tn, tn)
                parts.append(head)
                parts.append(data)
                cid.append(c)
                t.append(tn)
                off.append(pos)
                pos += len(head) + len(data)
            records = np.frombuffer(b"".join(parts), dtype=np.uint8)
            index = np.array([cid, t, off], dtype=np.int64)
        n = index.shape[1]
        if not n:
            return
        packed = self._zstd.compress(records)  # zstandard and zlib release the GIL
        size = max(self._channel_ids) + 1
        chan_off = np.empty(size, dtype=np.int64)
        counts = np.empty(size, dtype=np.int64)
        span = np.empty(2, dtype=np.int64)
        idx_buf = np.empty(15 * size + 16 * n, dtype=np.uint8)
        head = _REC.pack(CHUNK, 8 + 8 + 8 + 4 + 4 + 4 + 8 + len(packed))
        start = self._pos
        idx_start = start + len(head) + 44 + len(packed)  # 44: the chunk fields before the data
        build = index_kernel if index_kernel is not None else _message_indexes
        idx_len = build(index[0], index[1], index[2], n, idx_start, idx_buf, chan_off, counts,
                        span)
        t_lo, t_hi = int(span[0]), int(span[1])
        head += struct.pack("<QQQI", t_lo, t_hi, records.size, zlib.crc32(records)) \
            + _str("zstd") + _U64.pack(len(packed))
        used = np.flatnonzero(chan_off >= 0)
        offs = np.empty(len(used), dtype=[("c", "<u2"), ("o", "<u8")])
        offs["c"], offs["o"] = used, chan_off[used]
        offs = offs.tobytes()
        self._channel_counts += counts
        self._chunk_indexes.append(_record(
            CHUNK_INDEX, struct.pack("<QQQQI", t_lo, t_hi, start, idx_start - start, len(offs))
            + offs + _U64.pack(idx_len) + _str("zstd")
            + struct.pack("<QQ", len(packed), records.size)))
        self._messages += n
        self._t_min = t_lo if self._t_min is None else min(self._t_min, t_lo)
        self._t_max = max(self._t_max, t_hi)
        self._writev([head, packed, idx_buf[:idx_len]])

    def finish(self) -> None:
        """DataEnd, the summary section, the footer and the closing magic; closes the file."""
        if self.finished:
            return
        self.finished = True
        try:
            # the CRC covers the data section before the DataEnd record (as mcap's readers check)
            self._write(_REC.pack(DATA_END, 4) + _U32.pack(self._crc), crc=False)
            summary_start = self._pos
            groups: list[tuple[int, bytes]] = []
            stats = (_U64.pack(self._messages) + _U16.pack(len(self._schemas))
                     + _U32.pack(len(self._channels)) + _U32.pack(0)
                     + _U32.pack(len(self._metadata_indexes)) + _U32.pack(len(self._chunk_indexes))
                     + _U64.pack(self._t_min or 0) + _U64.pack(self._t_max))
            counts = b"".join(_U16.pack(c) + _U64.pack(int(self._channel_counts[c]))
                              for c in self._channel_ids[1:])
            stats += _U32.pack(len(counts)) + counts
            for op, recs in ((SCHEMA, self._schemas), (CHANNEL, self._channels),
                             (STATISTICS, [_record(STATISTICS, stats)]),
                             (CHUNK_INDEX, self._chunk_indexes),
                             (METADATA_INDEX, self._metadata_indexes)):
                if recs:
                    groups.append((op, b"".join(recs)))
            summary, offsets, pos = [], [], summary_start
            for op, data in groups:
                summary.append(data)
                offsets.append(_record(SUMMARY_OFFSET, bytes([op]) + _U64.pack(pos)
                                       + _U64.pack(len(data))))
                pos += len(data)
            offset_start = pos
            body = b"".join(summary) + b"".join(offsets)
            footer_head = _REC.pack(FOOTER, 20) + _U64.pack(summary_start) + _U64.pack(offset_start)
            crc = zlib.crc32(body + footer_head)
            self._write(body + footer_head + _U32.pack(crc) + MAGIC, crc=False)
        finally:
            self.close()

    def close(self) -> None:
        """Close the file without finishing it (what a crash leaves; ``finish`` calls it)."""
        if self._fd >= 0:
            fd, self._fd = self._fd, -1
            os.close(fd)


def _message_indexes(cid, t, off, n, base, out, chan_off, counts, span) -> int:
    """The MessageIndex records of a chunk into ``out`` (numpy, for chunks without built
    records; as ``_kernels.message_indexes``); returns their length."""
    counts[:] = np.bincount(cid[:n], minlength=counts.size)
    span[0], span[1] = t[:n].min(), t[:n].max()
    pos = 0
    chan_off[:] = -1
    for c in np.flatnonzero(counts).tolist():
        sel = np.flatnonzero(cid[:n] == c)
        body = np.empty((sel.size, 2), dtype="<u8")
        body[:, 0], body[:, 1] = t[sel], off[sel]
        rec = _record(MESSAGE_INDEX, _U16.pack(c) + _U32.pack(body.nbytes) + body.tobytes())
        out[pos:pos + len(rec)] = np.frombuffer(rec, dtype=np.uint8)
        chan_off[c] = base + pos
        pos += len(rec)
    return pos


# ---------------------------------------------------------------------- scanning
#
# What a file can look like, and what the scanner makes of it:
#
# - finished: ... DataEnd, summary, footer, closing magic.  The DataEnd record's CRC covers
#   the whole data section and the footer's CRC the summary, so any flipped byte is found.
# - killed or cut (a prefix of a file): the records up to the cut are read, the cut record is
#   dropped; ``truncated``.  A tail of zero bytes (pages a crash left unwritten) is a cut too.
# - damaged (a chunk that fails its CRC, a record that is no record, a record running past the
#   end of a file that ends with the closing magic): reading stops there; ``corrupt`` says
#   what and where.  Everything before it is as written (chunks are CRC-checked; the records
#   outside chunks of an unfinished file have no CRC in MCAP).

#: The opcodes ``McapWriter`` puts in the data section; in a file whose header names this
#: writer (``twin.log format ...``) any other opcode there is damage, not a record to skip.
_TWIN_DATA_OPS = frozenset({HEADER, SCHEMA, CHANNEL, METADATA, CHUNK, MESSAGE_INDEX, DATA_END})
_KNOWN_OPS = frozenset(range(1, 0x10))
#: The largest chunk (uncompressed) believed: a block of 100 rows is about 100 kB.
MAX_CHUNK = 1 << 30
_FOOTER_LEN = 9 + 20


@dataclass
class Channel:
    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    metadata: dict[str, str]
    schema_id: int = 0


@dataclass
class Scan:
    """What a linear pass over a file found.

    Attributes:
        library, profile: from the header.
        channels: ``{id: Channel}`` in the order they appear.
        schemas: ``{id: (name, encoding, data)}``.
        metadata: ``[(name, {key: value})]`` in file order.
        messages: ``{channel id: [(log time ns, payload)]}`` of the wanted channels.
        sequences: ``{channel id: [sequence number]}`` of the same messages.
        counts: ``{channel id: messages}`` of every channel.
        complete: the data section ended (DataEnd, its CRC right) and the summary, the footer
            and the closing magic follow (the summary's CRC right).
        data_end: the data section ended (DataEnd read, its CRC right): every record written
            before the summary is here.
        truncated: the file ends before its DataEnd record (a killed writer, a cut copy).
        corrupt: what is damaged and where (a chunk failing its CRC, bytes that are no
            record, ...), reading stopped there; None if nothing was found.
        error: why reading stopped before the end (None when complete): the cut, the damage,
            or a cut or damaged summary after an intact data section.
        size: bytes in the file; intact: bytes from its start read as valid records.
    """

    library: str = ""
    profile: str = ""
    channels: dict[int, Channel] = field(default_factory=dict)
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    messages: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)
    sequences: dict[int, list[int]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    complete: bool = False
    data_end: bool = False
    truncated: bool = False
    corrupt: str | None = None
    error: str | None = None
    size: int = 0
    intact: int = 0


class _Cut(Exception):
    """The file ends inside a record (or before its data section does)."""


class _Bad(Exception):
    """Bytes that are not what a valid file holds there."""


def _read_str(buf, pos: int, limit: int) -> tuple[str, int]:
    if pos + 4 > limit:
        raise _Bad("a string runs past the end of its record")
    n = _U32.unpack_from(buf, pos)[0]
    end = pos + 4 + n
    if end > limit:
        raise _Bad("a string runs past the end of its record")
    return bytes(buf[pos + 4:end]).decode(), end


def _read_map(buf, pos: int, limit: int) -> tuple[dict[str, str], int]:
    if pos + 4 > limit:
        raise _Bad("a map runs past the end of its record")
    end = pos + 4 + _U32.unpack_from(buf, pos)[0]
    if end > limit:
        raise _Bad("a map runs past the end of its record")
    pos += 4
    out = {}
    while pos < end:
        k, pos = _read_str(buf, pos, end)
        v, pos = _read_str(buf, pos, end)
        out[k] = v
    return out, end


def scan(path, want=None, on_metadata=None, on_messages=None) -> Scan:
    """Read ``path`` front to back (never through its summary).

    Args:
        want: a predicate on a :class:`Channel`: keep the messages of the channels it accepts
            (None: keep none; counts are kept for all).
        on_metadata: called with (name, values) for each Metadata record as it is read (may
            raise, e.g. to reject a file by its format as early as possible).
        on_messages: called with ``[(channel id, sequence, log time, publish time,
            payload)]`` for each intact chunk (and each message outside a chunk), in file
            order, interleaved with ``on_metadata`` as the records are in the file.

    A cut, killed or damaged file is not an error here: see ``truncated``, ``corrupt`` and
    ``error`` of the :class:`Scan`.  Raises ValueError if the file does not start with the
    MCAP magic, OSError if it cannot be read.
    """
    out = Scan()
    path = Path(path)
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        out.size = size
        if size < len(MAGIC):
            raise ValueError(f"{path}: not an MCAP file ({size} bytes)")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            buf = memoryview(mm)
            try:
                if buf[:len(MAGIC)] != MAGIC:
                    raise ValueError(f"{path}: not an MCAP file (no MCAP magic)")
                _scan(buf, out, want, on_metadata, on_messages)
            finally:
                buf.release()
    return out


def _scan(buf, out: Scan, want, on_metadata, on_messages) -> None:
    pos, end = len(MAGIC), len(buf)
    nxt = end
    # a file ending in the closing magic was finished: a record running past its end is damage
    finished = end >= 2 * len(MAGIC) + 9 + _FOOTER_LEN and bytes(buf[end - len(MAGIC):]) == MAGIC
    twin = False
    try:
        while True:
            nxt = end
            if pos == end:
                raise _Cut(f"EndOfFile: no DataEnd, summary or footer after the record "
                           f"ending at byte {pos} (the writer was killed or the file cut)")
            if pos + 9 > end:
                raise _Cut(f"EndOfFile: a record header at byte {pos} is cut")
            op, length = _REC.unpack_from(buf, pos)
            body = pos + 9
            nxt = body + length
            if nxt > end:
                raise _Cut(f"EndOfFile: the record at byte {pos} (opcode {op:#04x}) is cut")
            if op == 0 and not np.frombuffer(buf[pos:], dtype=np.uint8).any():
                raise _Cut(f"EndOfFile: the file ends in {end - pos} zero bytes from byte "
                           f"{pos} (never written)")
            if op not in _KNOWN_OPS or (twin and op not in _TWIN_DATA_OPS):
                raise _Bad(f"no valid record at byte {pos} (opcode {op:#04x})")
            if pos == len(MAGIC) and op != HEADER:
                raise _Bad(f"no header record at byte {pos}")
            if op == CHUNK:
                _chunk(buf, pos, body, nxt, out, want, on_messages)
            elif op == MESSAGE:
                _messages(out, [_message(buf, body, nxt, pos)], on_messages)
            elif op == SCHEMA:
                _add_schema(out, _schema(buf, body, nxt))
            elif op == CHANNEL:
                _add_channel(out, _channel(buf, body, nxt), want)
            elif op == METADATA:
                name, p = _read_str(buf, body, nxt)
                values, _ = _read_map(buf, p, nxt)
                out.metadata.append((name, values))
                if on_metadata is not None:
                    on_metadata(name, values)
            elif op == HEADER:
                if pos != len(MAGIC):
                    raise _Bad(f"a second header record at byte {pos}")
                out.profile, p = _read_str(buf, body, nxt)
                out.library, _ = _read_str(buf, p, nxt)
                twin = out.library.startswith("twin.log format")
            elif op == DATA_END:
                if length < 4:
                    raise _Bad(f"a DataEnd record of {length} bytes at byte {pos}")
                crc = _U32.unpack_from(buf, body)[0]
                if crc and zlib.crc32(buf[:pos]) != crc:
                    raise _Bad(f"the data section fails its CRC (DataEnd at byte {pos}): "
                               f"flipped or overwritten bytes before it")
                out.data_end = True
                pos = nxt
                break
            elif op == FOOTER:
                raise _Bad(f"a footer at byte {pos} before the DataEnd record")
            pos = nxt
        _footer(buf, pos, end, out)
    except _Cut as e:
        if finished:
            out.corrupt = (f"{e}, in a file that ends with the closing magic of a finished "
                           f"file: a damaged record length")
        else:
            out.truncated = True
        out.error = out.corrupt or str(e)
    except (_Bad, struct.error, UnicodeDecodeError, zstandard.ZstdError) as e:
        zeros = None if finished else _zero_tail(buf, pos, nxt)
        if zeros is not None:  # a record whose end was never written (a crash): a cut
            out.truncated = True
            out.error = (f"EndOfFile: the record at byte {pos} ends in zero bytes from byte "
                         f"{zeros} to the end of the file (never written)")
        elif isinstance(e, _Bad):
            out.corrupt = out.error = str(e)
        else:
            out.corrupt = out.error = f"the record at byte {pos}: {type(e).__name__}: {e}"
    out.intact = pos


def _zero_tail(buf, pos: int, nxt: int) -> int | None:
    """Where the zero bytes start that fill the file from inside the record ``pos..nxt`` to
    its end (what a crash leaves of pages never written), or None."""
    nz = np.flatnonzero(np.frombuffer(buf[pos:], dtype=np.uint8))
    first_zero = pos + int(nz[-1]) + 1 if nz.size else pos
    return first_zero if first_zero < min(nxt, len(buf)) else None


def _footer(buf, pos: int, end: int, out: Scan) -> None:
    """After the DataEnd record at ``pos``: the summary, the footer, the closing magic."""
    f = end - len(MAGIC) - _FOOTER_LEN
    if f < pos or bytes(buf[end - len(MAGIC):]) != MAGIC:
        out.error = (f"the summary section or footer after byte {pos} is cut or damaged "
                     f"(the data section is intact)")
        return
    op, length = _REC.unpack_from(buf, f)
    s0, o0, crc = struct.unpack_from("<QQI", buf, f + 9)
    if op != FOOTER or length != 20 or not (s0 == 0 or pos <= s0 <= f) \
            or not (o0 == 0 or max(s0, pos) <= o0 <= f):
        out.error = f"no valid footer at byte {f} (the data section is intact)"
        return
    if crc and s0 and zlib.crc32(buf[s0:f + 9 + 16]) != crc:
        out.error = "the summary section fails its CRC (the data section is intact)"
        return
    out.complete = True


def _schema(buf, body: int, nxt: int):
    if body + 2 > nxt:
        raise _Bad("a schema record too short")
    sid = _U16.unpack_from(buf, body)[0]
    name, p = _read_str(buf, body + 2, nxt)
    enc, p = _read_str(buf, p, nxt)
    if p + 4 > nxt or p + 4 + _U32.unpack_from(buf, p)[0] > nxt:
        raise _Bad("a schema's data runs past the end of its record")
    n = _U32.unpack_from(buf, p)[0]
    return sid, name, enc, bytes(buf[p + 4:p + 4 + n])


def _add_schema(out: Scan, rec) -> None:
    sid, name, enc, data = rec
    out.schemas.setdefault(sid, (name, enc, data))


def _channel(buf, body: int, nxt: int):
    if body + 4 > nxt:
        raise _Bad("a channel record too short")
    cid, sid = struct.unpack_from("<HH", buf, body)
    topic, p = _read_str(buf, body + 4, nxt)
    enc, p = _read_str(buf, p, nxt)
    meta, _ = _read_map(buf, p, nxt)
    return cid, sid, topic, enc, meta


def _add_channel(out: Scan, rec, want) -> None:
    cid, sid, topic, enc, meta = rec
    if cid in out.channels:
        return
    name, senc, _ = out.schemas.get(sid, ("", "", b""))
    ch = Channel(cid, topic, enc, name, senc, meta, sid)
    out.channels[cid] = ch
    out.counts.setdefault(cid, 0)
    if want is not None and want(ch):
        out.messages[cid] = []
        out.sequences[cid] = []


def _message(buf, body: int, nxt: int, where: int):
    if nxt - body < 22:
        raise _Bad(f"a message record too short (at byte {where})")
    cid, seq, t, pub = struct.unpack_from("<HIQQ", buf, body)
    return cid, seq, t, pub, body + 22, nxt, buf


def _messages(out: Scan, msgs, on_messages) -> None:
    full = [] if on_messages is not None else None
    for cid, seq, t, pub, a, b, buf in msgs:
        out.counts[cid] = out.counts.get(cid, 0) + 1
        lst = out.messages.get(cid)
        payload = None
        if lst is not None:
            payload = bytes(buf[a:b])
            lst.append((t, payload))
            out.sequences[cid].append(seq)
        if full is not None:
            full.append((cid, seq, t, pub, payload if payload is not None else bytes(buf[a:b])))
    if full:
        on_messages(full)


def _chunk(buf, pos: int, body: int, nxt: int, out: Scan, want, on_messages) -> None:
    """A chunk: checked (sizes, CRC) and parsed whole before anything of it is kept."""
    if nxt - body < 40:
        raise _Bad(f"a chunk record too short at byte {pos}")
    t0, t1, usize, crc = struct.unpack_from("<QQQI", buf, body)
    comp, p = _read_str(buf, body + 28, nxt)
    if p + 8 > nxt:
        raise _Bad(f"the chunk at byte {pos} is too short")
    n = _U64.unpack_from(buf, p)[0]
    if p + 8 + n > nxt:
        raise _Bad(f"the chunk at byte {pos}: its data runs past the end of its record")
    if usize > MAX_CHUNK:
        raise _Bad(f"the chunk at byte {pos} claims {usize} bytes uncompressed")
    data = buf[p + 8:p + 8 + n]
    if comp == "zstd":
        try:
            if zstandard.frame_content_size(data) not in (-1, usize):
                raise _Bad(f"the chunk at byte {pos}: its two sizes disagree")
            records = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        except zstandard.ZstdError as e:
            raise _Bad(f"the chunk at byte {pos} does not decompress ({e}: flipped or "
                       f"overwritten bytes)") from None
    elif comp == "":
        records = bytes(data)
    else:
        raise _Bad(f"the chunk at byte {pos}: compression {comp!r} not supported")
    if len(records) != usize or (crc and zlib.crc32(records) != crc):
        raise _Bad(f"the chunk at byte {pos} fails its CRC (flipped or overwritten bytes)")
    view = memoryview(records)
    q, e = 0, len(records)
    msgs, defs = [], []
    while q < e:
        if q + 9 > e:
            raise _Bad(f"the chunk at byte {pos}: a record header is cut inside it")
        op, length = _REC.unpack_from(view, q)
        b, nn = q + 9, q + 9 + length
        if nn > e:
            raise _Bad(f"the chunk at byte {pos}: a record runs past its end")
        if op == MESSAGE:
            msgs.append(_message(view, b, nn, pos))
        elif op == SCHEMA:
            defs.append((SCHEMA, _schema(view, b, nn)))
        elif op == CHANNEL:
            defs.append((CHANNEL, _channel(view, b, nn)))
        else:
            raise _Bad(f"the chunk at byte {pos} holds a record of opcode {op:#04x}")
        q = nn
    for op, rec in defs:
        if op == SCHEMA:
            _add_schema(out, rec)
        else:
            _add_channel(out, rec, want)
    _messages(out, msgs, on_messages)
