"""The constants of the log format (version, channel names, event levels) and the metadata
encoding shared by the writer and the reader.

Log format 5 (this one): every tick row in binary blocks on ``/ticks`` (``twin.log.codec``,
codec version 3), at the resolution the channel's metadata names (``twin.log.resolution``),
Foxglove-facing protobuf topics derived from them (``twin.log.fox``), events as
``foxglove.Log`` on ``/events``.  Format 4 is the same with exact rows; formats 3 and 2 with
codec-2 and codec-1 blocks; all are still read.  Log format 1 (JSON messages per topic per
tick) is no longer read: ``read_run`` names the format it found and fails.
"""

from __future__ import annotations

import json
from types import MappingProxyType
from typing import Any

#: A JSON value (what a metadata record's value is).
Json = dict[str, "Json"] | list["Json"] | str | int | float | bool | None

__all__ = ["LOG_FORMAT", "READ_FORMATS", "LEVELS", "FOXGLOVE_LOG_LEVELS", "TICKS_TOPIC",
           "TICKS_ENCODING", "EVENTS_TOPIC", "TF_TOPIC", "LogFormatError", "LogValidationError",
           "encode_metadata", "encode_metadata_value", "decode_metadata_value"]

#: Version of the layout of a run log (channels, block codec, metadata records).  Format 3
#: is format 2 with tick blocks of codec version 2 (``twin.log.codec``: the FIXED
#: predictor), which a reader of format 2 cannot decode; format 4 is format 3 with blocks of
#: codec version 3 (the PRODUCT predictor), which a reader of format 3 cannot decode; format 5
#: is format 4 whose rows may be rounded (``twin.log.resolution``; the ``/ticks`` channel's
#: ``resolution`` says how), which a reader of format 4 would take for exact values.
LOG_FORMAT = "5"
#: The formats this version reads: 2 (codec 1 blocks), 3 (codec 2), 4 and 5 (codec 3).
READ_FORMATS = ("2", "3", "4", "5")

#: The channel of the tick blocks, and its MCAP message encoding (no schema: the layout is in
#: the channel's metadata, the block format in docs/logging.md and ``twin.log.codec``).
TICKS_TOPIC = "/ticks"
TICKS_ENCODING = "twin.tickblock"
EVENTS_TOPIC = "/events"
TF_TOPIC = "/tf"

#: Event levels, and the ``foxglove.LogLevel`` value each maps to on ``/events``.
FOXGLOVE_LOG_LEVELS = MappingProxyType({"debug": 1, "info": 2, "warning": 3, "error": 4})
LEVELS = tuple(FOXGLOVE_LOG_LEVELS)


class LogValidationError(ValueError):
    """Rows, events or metadata handed to the logger are not what the log can hold."""


class LogFormatError(ValueError):
    """The file is a run log of another format version (or no run log of this project)."""


# ---------------------------------------------------------------------- metadata values
# MCAP metadata maps strings to strings.  A value is stored as it is when it is a string
# that does not parse as JSON (so "free_motion" stays readable in any MCAP tool), and as its
# JSON text otherwise (numbers, booleans, None, lists, dicts, and strings such as "42" or
# "true", which would otherwise come back as a number or a boolean).  Decoding parses JSON and
# falls back to the raw string, which makes the round trip exact.  NaN and infinities are
# allowed (as Python's json writes them, NaN / Infinity): parameters such as an unlimited
# force bound are legitimate.


def _json_default(obj: Any) -> Any:
    tolist = getattr(obj, "tolist", None)  # numpy arrays and scalars
    if tolist is not None:
        return tolist()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _parses(text: str) -> bool:
    try:
        json.loads(text)
    except ValueError:
        return False
    return True


def encode_metadata_value(value: Json) -> str:
    """The MCAP metadata string for ``value`` (see the rule above)."""
    if isinstance(value, str) and not _parses(value):
        return value
    return json.dumps(value, separators=(",", ":"), default=_json_default)


def decode_metadata_value(text: str) -> Json:
    """Inverse of :func:`encode_metadata_value`."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def encode_metadata(record: str, values: Any) -> dict[str, str]:
    """``values`` (a dict with string keys) as an MCAP metadata map, for record ``record``."""
    if not isinstance(values, dict):
        raise TypeError(f"metadata {record!r}: expected a dict, got {type(values).__name__}")
    out = {}
    for key, value in values.items():
        if not isinstance(key, str):
            raise TypeError(f"metadata {record!r}: keys must be strings, got {key!r}")
        try:
            out[key] = encode_metadata_value(value)
        except (TypeError, ValueError) as e:
            raise TypeError(f"metadata {record!r}, key {key!r}: {e}") from None
    return out
