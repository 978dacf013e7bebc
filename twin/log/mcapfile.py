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
writer) reads up to its last complete record; chunks are CRC-checked.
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

__all__ = ["MAGIC", "McapWriter", "Scan", "scan"]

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


@dataclass
class Channel:
    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    metadata: dict[str, str]


@dataclass
class Scan:
    """What a linear pass over a file found.

    Attributes:
        library, profile: from the header.
        channels: ``{id: Channel}`` in the order they appear.
        schemas: ``{id: (name, encoding, data)}``.
        metadata: ``[(name, {key: value})]`` in file order.
        messages: ``{channel id: [(log time ns, payload)]}`` of the wanted channels.
        counts: ``{channel id: messages}`` of every channel.
        complete: the data section ended (DataEnd), a footer and the closing magic follow.
        error: why reading stopped early (None when complete).
    """

    library: str = ""
    profile: str = ""
    channels: dict[int, Channel] = field(default_factory=dict)
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    messages: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    complete: bool = False
    error: str | None = None


class _Stop(Exception):
    pass


def _read_str(buf, pos: int) -> tuple[str, int]:
    n = _U32.unpack_from(buf, pos)[0]
    end = pos + 4 + n
    if end > len(buf):
        raise _Stop("string past the end of its record")
    return bytes(buf[pos + 4:end]).decode(), end


def _read_map(buf, pos: int) -> tuple[dict[str, str], int]:
    n = _U32.unpack_from(buf, pos)[0]
    end = pos + 4 + n
    pos += 4
    out = {}
    while pos < end:
        k, pos = _read_str(buf, pos)
        v, pos = _read_str(buf, pos)
        out[k] = v
    return out, end


def scan(path, want=None, on_metadata=None) -> Scan:
    """Read ``path`` front to back.

    Args:
        want: a predicate on a :class:`Channel`: keep the messages of the channels it accepts
            (None: keep none; counts are kept for all).
        on_metadata: called with (name, values) for each Metadata record as it is read (may
            raise, e.g. to reject a file by its format as early as possible).

    Raises ValueError if the file does not start with the MCAP magic.
    """
    out = Scan()
    path = Path(path)
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size < len(MAGIC):
            raise ValueError(f"{path}: not an MCAP file ({size} bytes)")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            buf = memoryview(mm)
            try:
                if buf[:len(MAGIC)] != MAGIC:
                    raise ValueError(f"{path}: not an MCAP file (no MCAP magic)")
                _scan(buf, out, want, on_metadata)
            finally:
                buf.release()
    return out


def _scan(buf, out: Scan, want, on_metadata) -> None:
    pos, end = len(MAGIC), len(buf)
    keep: dict[int, list] = {}
    data_end = False
    try:
        while pos < end:
            if pos + 9 > end:
                raise _Stop(f"EndOfFile: a record header at byte {pos} is cut")
            op, length = _REC.unpack_from(buf, pos)
            body = pos + 9
            nxt = body + length
            if nxt > end:
                raise _Stop(f"EndOfFile: the record at byte {pos} (opcode {op}) is cut")
            if op == CHUNK:
                _chunk(buf, body, nxt, out, keep, want)
            elif op in (SCHEMA, CHANNEL, MESSAGE):
                _inner(buf, op, body, nxt, out, keep, want)
            elif op == METADATA:
                name, p = _read_str(buf, body)
                values, _ = _read_map(buf, p)
                out.metadata.append((name, values))
                if on_metadata is not None:
                    on_metadata(name, values)
            elif op == HEADER:
                out.profile, p = _read_str(buf, body)
                out.library, _ = _read_str(buf, p)
            elif op == DATA_END:
                data_end = True
            elif op == FOOTER:
                if data_end and bytes(buf[nxt:nxt + len(MAGIC)]) == MAGIC:
                    out.complete = True
                else:
                    raise _Stop("a footer without the closing magic")
                break
            pos = nxt
        else:
            raise _Stop("EndOfFile: no footer")
    except _Stop as e:
        out.error = str(e)
    except (struct.error, UnicodeDecodeError, zstandard.ZstdError) as e:
        out.error = f"{type(e).__name__}: {e} (at byte {pos})"
    out.messages = keep


def _chunk(buf, body: int, nxt: int, out: Scan, keep, want) -> None:
    t0, t1, usize, crc = struct.unpack_from("<QQQI", buf, body)
    comp, p = _read_str(buf, body + 28)
    n = _U64.unpack_from(buf, p)[0]
    data = buf[p + 8:p + 8 + n]
    if p + 8 + n > nxt:
        raise _Stop("a chunk's records run past its end")
    if comp == "zstd":
        records = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
    elif comp == "":
        records = bytes(data)
    else:
        raise _Stop(f"chunk compression {comp!r} not supported")
    if len(records) != usize or (crc and zlib.crc32(records) != crc):
        raise _Stop("a chunk fails its CRC")
    view = memoryview(records)
    q, e = 0, len(records)
    while q < e:
        op, length = _REC.unpack_from(view, q)
        _inner(view, op, q + 9, q + 9 + length, out, keep, want)
        q += 9 + length


def _inner(buf, op: int, body: int, nxt: int, out: Scan, keep, want) -> None:
    if op == MESSAGE:
        cid = _U16.unpack_from(buf, body)[0]
        out.counts[cid] = out.counts.get(cid, 0) + 1
        lst = keep.get(cid)
        if lst is not None:
            t = _U64.unpack_from(buf, body + 6)[0]
            lst.append((t, bytes(buf[body + 22:nxt])))
    elif op == CHANNEL:
        cid, sid = struct.unpack_from("<HH", buf, body)
        topic, p = _read_str(buf, body + 4)
        enc, p = _read_str(buf, p)
        meta, _ = _read_map(buf, p)
        if cid not in out.channels:
            name, senc, _ = out.schemas.get(sid, ("", "", b""))
            ch = Channel(cid, topic, enc, name, senc, meta)
            out.channels[cid] = ch
            out.counts.setdefault(cid, 0)
            if want is not None and want(ch):
                keep[cid] = []
    elif op == SCHEMA:
        sid = _U16.unpack_from(buf, body)[0]
        name, p = _read_str(buf, body + 2)
        enc, p = _read_str(buf, p)
        n = _U32.unpack_from(buf, p)[0]
        out.schemas.setdefault(sid, (name, enc, bytes(buf[p + 4:p + 4 + n])))
