"""``recover``: a finished run log rebuilt from a killed, cut or damaged one (what ``mcap
recover`` does, for the twin's logs): ``twin log recover BROKEN.mcap --out FIXED.mcap``.

The new file holds every intact record of the old one, in the same order: the header, the
schemas and channels, the metadata records, and every chunk up to the last tick block that
decodes (a chunk is intact when it is complete and passes its CRC; the blocks after a lost
one cannot be decoded, their chunks are left out).  Then a ``run_end`` record ``{status:
"recovered", reason, t_end, rows, original_status, ...}`` (the old one, if the run got to
write it, is replaced, its status kept as ``original_status``), the summary, the footer: a
file ``read_run`` reads as complete, and any MCAP reader as an indexed file.  The messages
are copied byte for byte (channel, sequence, log and publish time, payload); chunks and
indexes are rebuilt.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .mcapfile import _MSG, MESSAGE, McapWriter, scan
from .reader import LogError, _num, read_run
from .schemas import TICKS_TOPIC, encode_metadata

__all__ = ["recover"]


def recover(src, dst) -> dict:
    """Write the finished log ``dst`` rebuilt from ``src``; returns what was kept:
    ``{"src", "out", "blocks", "rows", "events", "t_end", "t_expected", "was", "reason",
    "dropped_bytes", "notice"}`` (``was``: the old status, ``unfinished`` for a killed run;
    ``notice``: the old file's one-line truncation notice or None).

    ``dst`` is written next to itself under a temporary name and renamed when finished, so
    it is either the whole new file or untouched.  Raises :class:`~twin.log.LogError` when
    ``src`` has nothing to rebuild from (not MCAP, cut before its tick channel, another log
    format), ValueError if ``dst`` is ``src``, OSError when reading or writing fails.
    """
    src, dst = Path(src), Path(dst)
    if dst.exists() and dst.resolve() == src.resolve():
        raise ValueError(f"--out: {str(dst)!r} is the file being recovered")
    run = read_run(src, salvage=True)
    rows = run.rows()
    notice = run.notice()
    keep = run.blocks
    why = run.corrupt or run.error or "nothing lost"
    items: list[tuple] = []
    s = scan(src, on_metadata=lambda name, values: items.append(("meta", name, values)),
             on_messages=lambda msgs: items.append(("msgs", msgs)))
    ticks = next(ch.id for ch in s.channels.values() if ch.topic == TICKS_TOPIC)
    old_end = run.metadata.get("run_end")
    end = {"status": "recovered", "reason": f"twin log recover: {why}",
           "t_end": run.t_end if run.t_end is not None else 0.0, "rows": int(len(rows)),
           "t_expected": run.t_expected, "original_status": run.status,
           "recovered_from": src.name, "dropped_bytes": int(run.size - run.intact)}
    if old_end is not None:
        end["original_reason"] = old_end.get("reason", "")
    if run.complete and not run.corrupt:  # a whole file: a copy, its own run_end kept
        end = dict(old_end) if old_end is not None else end
    tmp = dst.with_name(f".{dst.name}.recover-{os.getpid()}")
    events = 0
    w = None
    try:
        w = McapWriter(tmp, profile=s.profile, library=s.library)
        schema_ids = {0: 0}
        for sid in sorted(s.schemas):
            name, enc, data = s.schemas[sid]
            schema_ids[sid] = w.add_schema(name, enc, data)
        channel_ids = {}
        for cid, ch in s.channels.items():
            channel_ids[cid] = w.add_channel(ch.topic, ch.message_encoding,
                                             schema_ids.get(ch.schema_id, 0), ch.metadata)
        events_ids = {cid for cid, ch in s.channels.items() if ch.topic == "/events"}
        blocks, stop = 0, False
        for item in items:
            if item[0] == "meta":
                if item[1] != "run_end":
                    w.add_metadata(item[1], item[2])
                continue
            if stop:
                continue
            msgs = item[1]
            n_ticks = sum(1 for m in msgs if m[0] == ticks)
            if blocks + n_ticks > keep:  # a block that does not decode, and all after it
                stop = True
                continue
            blocks += n_ticks
            events += sum(1 for m in msgs if m[0] in events_ids)
            _write_chunk(w, msgs, channel_ids)
        w.add_metadata("run_end", encode_metadata("run_end", end))
        w.finish()
        check = read_run(tmp)
        if not check.complete or len(check.rows()) != len(rows):
            raise LogError(f"{src}: the rebuilt file does not read back whole (a bug: "
                           f"{check.error})")
        os.replace(tmp, dst)
    except BaseException:
        if w is not None:
            w.close()
        tmp.unlink(missing_ok=True)
        raise
    return {"src": str(src), "out": str(dst), "blocks": blocks, "rows": int(len(rows)),
            "events": events, "t_end": run.t_end, "t_expected": run.t_expected,
            "was": run.status, "reason": why, "dropped_bytes": int(run.size - run.intact),
            "notice": notice, "t_end_text": _num(run.t_end) if run.t_end is not None else None}


def _write_chunk(w: McapWriter, msgs, channel_ids: dict[int, int]) -> None:
    """One chunk of ``msgs`` ``[(channel, sequence, log time, publish time, payload)]``,
    channels renumbered as in the new file; the records otherwise byte for byte."""
    parts, cids, ts, offs = [], [], [], []
    pos = 0
    for cid, seq, t, pub, payload in msgs:
        c = channel_ids.get(cid)
        if c is None:  # a message of a channel never defined: nothing can read it
            continue
        head = _MSG.pack(MESSAGE, 22 + len(payload), c, seq, t, pub)
        parts += (head, payload)
        cids.append(c)
        ts.append(t)
        offs.append(pos)
        pos += len(head) + len(payload)
    if not cids:
        return
    records = np.frombuffer(b"".join(parts), dtype=np.uint8)
    w.write_records(records, np.array([cids, ts, offs], dtype=np.int64))
