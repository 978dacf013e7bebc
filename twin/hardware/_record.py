"""Result records: a struct of arrays that unpacks like a tuple.

The kernels write each field of a result into an array the Python method allocated, so a
record only holds those arrays and names them; reading a field costs an attribute look-up
(each subclass declares its fields as typed read-only properties over ``_data``).
"""

from __future__ import annotations

from collections.abc import Iterator

from twin._types import AnyArray


class Record:
    """Base of a struct of arrays; subclasses list ``_fields`` as (name, dtype) pairs."""

    __slots__ = ("_data",)
    _fields: tuple[tuple[str, type], ...] = ()

    def __init__(self, *values: AnyArray) -> None:
        if len(values) != len(self._fields):
            raise TypeError(f"{type(self).__name__}: expected {len(self._fields)} fields")
        self._data = values  # the arrays the kernels filled, of the dtypes in _fields

    def __iter__(self) -> Iterator[AnyArray]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._fields)

    def __repr__(self) -> str:
        body = ", ".join(f"{name}={v!r}" for (name, _), v in zip(self._fields, self._data,
                                                                   strict=True))
        return f"{type(self).__name__}({body})"
