"""The tick block: a block of rows (every value of every tick), lossless, in a few bytes a value.

One block is the payload of one ``/ticks`` message.  Each column of the block is replaced by
the residual of a predictor chosen per column and per block (the smallest residuals win), the
residuals' bytes are grouped by significance ("byte planes", an all-zero plane is left out),
and the MCAP chunk holding the message is compressed with zstd, which then finds long runs of
zero high bytes and the skewed distribution of the others.  Every float64 comes back
bit-identical (NaN payloads and the sign of zero included): the predictors work on the
64-bit patterns, and the decoder recomputes each prediction with the same IEEE operations.

Predictors continue across blocks (from the last three rows of the previous block; zeros
before the first), so blocks are decoded in file order, which is how a log is read anyway.

Byte layout of a block (little-endian; docs/logging.md has the same table):

========  ======  =============================================================
offset    size    field
========  ======  =============================================================
0         4       magic ``b"TWTB"``
4         2       codec version (3; a decoder reads 2, without PRODUCT, and 1,
                  without FIXED, too)
6         2       width ``w`` (columns)
8         4       ``n`` (rows)
12        4       reserved, 0
16        8       ``h`` (float64): the step of the INTEGRAL predictor, NaN if unused
24        4 w     per column: mode (u8), plane mask (u8, bit p set = byte plane p
                  stored), reference column (u16, 0 if the mode has none; FIXED: its
                  scale s)
24 + 4 w  8 p     the constants (float64) of the ``p`` PRODUCT columns, in column
                  order (codec version 3)
24+4w+8p  k n     the stored planes, from plane 7 (most significant byte) down to
                  plane 0, within a plane the columns in order, ``n`` bytes each
                  (byte p of the column's residuals, rows in order); ``k`` = number
                  of mask bits set
========  ======  =============================================================

Residual ``r[k]`` (uint64) of row ``k`` of a column with bit pattern ``u`` (the float64 as
uint64), arithmetic modulo 2**64, ``zz`` the zigzag map of a signed difference
(``(d << 1) ^ (d >> 63)``: small magnitudes become small numbers):

- RAW (0): ``u[k]``
- DELTA (1), DELTA2 (2), DELTA3 (3): ``zz`` of the first, second, third difference of ``u``
  along the rows
- INTEGRAL (4): ``zz(u[k] - bits(x[k-1] + h * v[k]))``, ``v`` the reference column (the
  ``integrates`` pairs of the layout: a joint position and its velocity)
- COPY (5): ``zz(u[k] - u_ref[k])``; COPYNEG (6): ``zz(u[k] - (u_ref[k] ^ 2**63))``, the
  reference's negation (the mapped pose of the master is often a signed permutation of it)
- FIXED (7, codec version 2): the values are ``k * 2**-s`` with integers ``|k| < 2**53``
  (the scale ``s`` in the reference field; the smallest that holds for the block and the
  row before it); the residual is ``zz(k[k] - k[k-1])`` of those integers.  Quantized
  readings are such: the F/T sensor's 2**-9 N, the controller time's 2**-32 s.  Their
  bit patterns jump with every change of exponent, the integers do not.
- PRODUCT (8, codec version 3): ``zz(u[k] - bits(c * x_ref[k]))``, ``c`` the column's
  constant in the block, finite and non-zero (the ``scales`` triples of the layout: a
  motor's torque is ``kt * current``, one IEEE multiplication, which a decoder repeats bit
  for bit; a NaN reference gives its own NaN back where NaN payloads propagate, as on
  x86-64 and ARM64 under Linux, the same limit as INTEGRAL's sum).

The reference of COPY and COPYNEG is an earlier column; that of INTEGRAL and PRODUCT is a
column whose own mode is RAW..DELTA3 or FIXED, so a decoder resolves every reference in
column order once the base columns are decoded.
"""

from __future__ import annotations

import struct

import numpy as np

from .ticks import TickLayout

__all__ = ["BlockDecoder", "BlockEncoder", "CodecError", "MAGIC", "VERSION", "MODE_NAMES"]

MAGIC = b"TWTB"
VERSION = 3
VERSIONS = (1, 2, 3)  # read
HISTORY = 3  # rows of state carried across blocks (DELTA3 needs three)
CHOICE_ROWS = 32  # rows on which the predictors are ranked
RAW, DELTA, DELTA2, DELTA3, INTEGRAL, COPY, COPYNEG, FIXED, PRODUCT = range(9)
MODE_NAMES = ("raw", "delta", "delta2", "delta3", "integral", "copy", "copyneg", "fixed",
              "product")
_BASE = 4  # modes below this need no other column; FIXED (7) needs none either
_LAST_MODE = {1: COPYNEG, 2: FIXED, 3: PRODUCT}  # per codec version
PRODUCT_ULPS = 2  # PRODUCT: constants tried on each side of the estimate x / ref (an ulp
#                    is enough for normal-range products; subnormal ones cost size only)

MAX_SCALE = 1023  # FIXED: the largest scale s (2**s a finite float64)

_HEADER = struct.Struct("<4sHHIId")
_COLUMN = np.dtype([("mode", "u1"), ("planes", "u1"), ("ref", "<u2")])
_SIGN = np.uint64(1 << 63)
_ONE = np.uint64(1)
_63 = np.uint64(63)


class CodecError(ValueError):
    """A block that this decoder cannot read (corrupt, other version, other width)."""


def _unzz(r: np.ndarray) -> np.ndarray:
    return (r >> _ONE) ^ (np.uint64(0) - (r & _ONE))


def _is_base(mode) -> np.ndarray:
    """Whether a column of this mode decodes without another column (RAW..DELTA3, FIXED)."""
    mode = np.asarray(mode)
    return (mode < _BASE) | (mode == FIXED)


def _step(t: np.ndarray, digits: int) -> float:
    """The integration step from the row times: their mean spacing rounded to ``digits``
    significant digits, which recovers a model step like 0.001 exactly from simulated times
    that carry the rounding of their accumulation (at t = 8 s the spacing of MuJoCo's time
    is 0.00099999999999945).  NaN without two distinct finite times."""
    t0, t1 = float(t[0]), float(t[-1])
    if len(t) < 2 or not (t1 > t0) or t1 - t0 == float("inf"):
        return float("nan")
    return float(f"{(t1 - t0) / (len(t) - 1):.{digits}g}")


#: Significant digits tried for the step (``_step``); the one with the smallest INTEGRAL
#: residuals wins at each choice of the predictors.
STEP_DIGITS = (6, 9, 12, 17)


class BlockEncoder:
    """Encodes successive blocks of one log (stateful: blocks must be decoded in order).

    Args:
        layout: the tick layout (its ``integrates`` pairs give the INTEGRAL candidates, its
            fields of equal name and width in several topics the COPY candidates).
        search_every: the predictor of each column is chosen on the first block and every
            ``search_every`` blocks after it, by the smallest residuals of every candidate on
            ``CHOICE_ROWS`` rows (the costly part: about 12 candidates per column); the blocks
            in between reuse the choice.
    """

    def __init__(self, layout: TickLayout, search_every: int = 4):
        self.width = w = layout.width
        self.search_every = max(1, int(search_every))
        self._state = np.zeros((w, HISTORY))  # last rows of the previous block, column-major
        self._h = float("nan")
        self._digits = STEP_DIGITS[0]
        self._blocks = 0
        iq, iv = [], []
        for tl in layout.topics:
            for name, rate in tl.integrates:
                qc, qw = layout.offsets[(tl.topic, name)]
                vc, vw = layout.offsets[(tl.topic, rate)]
                if qw != vw:
                    raise ValueError(f"{tl.topic}: integrates ({name}, {rate}) of different "
                                     f"widths {qw} and {vw}")
                iq += range(qc, qc + qw)
                iv += range(vc, vc + vw)
        self._iq = np.array(iq, dtype=np.int64)
        self._iv = np.array(iv, dtype=np.int64)
        rates = set(iv)
        sc, sr = [], []
        for tl in layout.topics:
            for name, topic, ref in tl.scales:
                xc, xw = layout.offsets[(tl.topic, name)]
                try:
                    rc, rw = layout.offsets[(topic, ref)]
                except KeyError:
                    continue  # the reference's topic is not in this layout: no candidate
                if xw != rw:
                    raise ValueError(f"{tl.topic}: scales ({name}, {topic}:{ref}) of different "
                                     f"widths {xw} and {rw}")
                sc += range(xc, xc + xw)
                sr += range(rc, rc + rw)
        # a PRODUCT column is nobody's reference: not a rate, not another product's factor
        keep = [i for i, c in enumerate(sc) if c not in rates and c not in sr]
        self._sc = np.array([sc[i] for i in keep], dtype=np.int64)
        self._sr = np.array([sr[i] for i in keep], dtype=np.int64)
        groups: dict[tuple, list[int]] = {}
        for tl in layout.topics:
            for name, width in tl.fields:
                c0 = layout.offsets[(tl.topic, name)][0]
                groups.setdefault((tl.kind, name, width), []).extend(range(c0, c0 + width))
        pc, pr = [], []
        factors = set(sr)
        for cols in groups.values():
            for c in cols:
                if c in rates or c in factors:  # INTEGRAL and PRODUCT references are base
                    continue
                for r in cols:
                    if r < c:
                        pc.append(c)
                        pr.append(r)
        self._pc = np.array(pc, dtype=np.int64)
        self._pr = np.array(pr, dtype=np.int64)
        self._mode = np.full(w, DELTA, dtype=np.uint8)
        self._ref = np.zeros(w, dtype=np.int64)
        self._mult = np.zeros(w)
        from . import _kernels  # numba: only the writer needs it, not the reader

        self._k = _kernels

    @property
    def state(self) -> np.ndarray:
        """The last rows of the previous block, (width, HISTORY), column-major: what the
        compiled ``_kernels.encode_block`` continues from (and updates)."""
        return self._state

    def plan(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """(modes, references, step, PRODUCT constants) for the next block, ``rows``:
        re-chosen on the first block and every ``search_every`` blocks.  Counts the block:
        encode it next, with ``_kernels.encode_block`` on :attr:`state` (what :meth:`encode`
        does)."""
        n, w = rows.shape
        if w != self.width or n < 1:
            raise ValueError(f"expected (n >= 1, {self.width}) rows, got {rows.shape}")
        search = self._blocks % self.search_every == 0
        self._blocks += 1
        if search and n >= 2:
            ext = np.empty((w, n + HISTORY))
            ext[:, :HISTORY] = self._state
            ext[:, HISTORY:] = rows.T
            self._digits = self._choose_step(ext, rows[:, 0])
            self._h = _step(rows[:, 0], self._digits)
            self._choose(ext, self._h)
        elif n >= 2:
            self._h = _step(rows[:, 0], self._digits)
        mode, ref, h = self._mode, self._ref, self._h
        if not np.isfinite(h) and (mode == INTEGRAL).any():  # no step known yet
            mode = np.where(mode == INTEGRAL, DELTA, mode).astype(np.uint8)
        return mode, ref, h, self._mult

    def encode(self, rows: np.ndarray) -> np.ndarray:
        """The block of ``rows`` ((n, width) float64, n >= 1) as a uint8 array."""
        rows = np.ascontiguousarray(rows, dtype=np.float64)
        mode, ref, h, mult = self.plan(rows)
        n, w = rows.shape
        out = np.empty(_HEADER.size + 12 * w + 8 * w * n, dtype=np.uint8)
        end = self._k.encode_block(self._state, rows, mode, ref, h, mult, out, 0)
        return out[:end]

    def _choose_step(self, ext: np.ndarray, t: np.ndarray) -> int:
        """The significant digits of the step whose INTEGRAL residuals are the smallest."""
        if not self._iq.size or len(t) < 2:
            return self._digits
        start = max(HISTORY, ext.shape[1] - CHOICE_ROWS)
        best, pick = None, self._digits
        c = np.zeros(self._iq.size, dtype=np.int64)
        for digits in STEP_DIGITS:
            h = _step(t, digits)
            if not np.isfinite(h):
                continue
            self._k.integral_costs(ext, start, h, self._iq, self._iv, c)
            if best is None or c.sum() < best:
                best, pick = int(c.sum()), digits
        return pick

    def _choose(self, ext: np.ndarray, h: float) -> None:
        """Set each column's predictor to the one with the smallest residuals on the last
        ``CHOICE_ROWS`` rows of this block (enough to rank predictors)."""
        w = self.width
        start = max(HISTORY, ext.shape[1] - CHOICE_ROWS)
        cost = np.zeros((5, w), dtype=np.int64)  # RAW..DELTA3, FIXED (-1: not exact)
        c_int = np.zeros(self._iq.size, dtype=np.int64)
        c_pos = np.zeros(self._pc.size, dtype=np.int64)
        c_neg = np.zeros(self._pc.size, dtype=np.int64)
        self._k.costs(ext, start, h, self._iq, self._iv, self._pc, self._pr, cost, c_int,
                      c_pos, c_neg)
        everything = np.arange(w)
        mode = cost[:4].argmin(axis=0).astype(np.uint8)  # ties: the simpler predictor
        best = cost[mode, everything]
        fixed = (cost[4] >= 0) & (cost[4] < best)
        mode[fixed], best[fixed] = FIXED, cost[4, fixed]
        ref = np.zeros(w, dtype=np.int64)
        if self._iq.size and np.isfinite(h):
            iq, iv = self._iq, self._iv
            better = c_int < best[iq]
            cols = iq[better]
            mode[cols], best[cols], ref[cols] = INTEGRAL, c_int[better], iv[better]
        if self._pc.size:
            pc, pr = self._pc, self._pr
            neg = c_neg < c_pos
            c = np.where(neg, c_neg, c_pos)
            order = np.lexsort((c, pc))  # by column, then cost: the first of each column wins
            first = np.ones(order.size, dtype=bool)
            first[1:] = pc[order][1:] != pc[order][:-1]
            pick = order[first]
            cols = pc[pick]
            better = c[pick] < best[cols]
            cols, pick = cols[better], pick[better]
            mode[cols] = np.where(neg[pick], COPYNEG, COPY)
            ref[cols] = pr[pick]
        mult = np.zeros(w)
        if self._sc.size:  # the motors' torques: kt * current
            self._k.choose_products(ext, h, self._sc, self._sr, PRODUCT_ULPS, mode, ref, mult)
        self._mode, self._ref, self._mult = mode, ref, mult


class BlockDecoder:
    """Decodes the blocks of one log in file order (the inverse of :class:`BlockEncoder`)."""

    def __init__(self, width: int):
        self.width = width
        self._state = np.zeros((width, HISTORY), dtype=np.uint64)

    def decode(self, payload: bytes) -> np.ndarray:
        """The (n, width) float64 rows of one block; CodecError if it cannot be read."""
        with np.errstate(all="ignore"):  # rows may hold inf and NaN: no warnings for them
            return self._decode(payload)

    def _decode(self, payload: bytes) -> np.ndarray:
        buf = memoryview(payload)
        if len(buf) < _HEADER.size:
            raise CodecError(f"tick block of {len(buf)} bytes is shorter than its header")
        magic, version, w, n, _, h = _HEADER.unpack_from(buf)
        if magic != MAGIC or version not in VERSIONS:
            raise CodecError(f"not a tick block of codec version {' or '.join(map(str, VERSIONS))}"
                             f" (magic {magic!r}, version {version})")
        if w != self.width:
            raise CodecError(f"tick block of {w} columns, the layout has {self.width}")
        off = _HEADER.size
        table = np.frombuffer(buf, dtype=_COLUMN, count=w, offset=off)
        off += table.nbytes
        modes, refs = table["mode"], table["ref"].astype(np.intp)
        if modes.max(initial=0) > _LAST_MODE[version]:
            raise CodecError(f"unknown predictor mode {int(modes.max())} for codec version "
                             f"{version}")
        products = np.flatnonzero(modes == PRODUCT)
        if len(buf) < off + 8 * products.size:
            raise CodecError(f"tick block of {len(buf)} bytes is shorter than its PRODUCT "
                             f"constants")
        mult = np.frombuffer(buf, dtype="<f8", count=products.size, offset=off)
        off += mult.nbytes
        present = np.unpackbits(table["planes"][:, None], axis=1, count=8, bitorder="little")
        stored = present.T[::-1].astype(bool)  # (8, w), plane 7 first
        k = int(stored.sum())
        if len(buf) != off + k * n:
            raise CodecError(f"tick block of {len(buf)} bytes, its table says {off + k * n}")
        planes = np.zeros((8, w, n), dtype=np.uint8)
        planes[stored] = np.frombuffer(buf, dtype=np.uint8, count=k * n, offset=off).reshape(k, n)
        R = np.ascontiguousarray(planes[::-1].transpose(1, 2, 0)).view(np.uint64)[:, :, 0]
        D = _unzz(R)
        S = self._state
        U = np.empty((w, n), dtype=np.uint64)
        sel = modes == RAW
        U[sel] = R[sel]
        for mode in (DELTA, DELTA2, DELTA3):
            sel = modes == mode
            if not sel.any():
                continue
            s0, s1, s2 = S[sel, 0:1], S[sel, 1:2], S[sel, 2:3]  # (k, 1) each, s2 the latest
            d = np.cumsum(D[sel], axis=1, dtype=np.uint64)  # the highest difference
            if mode == DELTA3:  # continue the second difference of the state rows
                d = np.cumsum(((s2 - s1) - (s1 - s0)) + d, axis=1, dtype=np.uint64)
            if mode >= DELTA2:  # continue the first difference
                d = np.cumsum((s2 - s1) + d, axis=1, dtype=np.uint64)
            U[sel] = s2 + d
        for c in np.flatnonzero(modes == FIXED):
            s = int(refs[c])
            if s > MAX_SCALE:
                raise CodecError(f"column {c}: FIXED scale {s} over {MAX_SCALE}")
            prev = float(S[c, 2:3].view(np.float64)[0]) * 2.0 ** s
            if not (abs(prev) < 2.0 ** 53 and prev == int(prev)):
                raise CodecError(f"column {c}: FIXED (scale {s}) after a value that is not "
                                 f"k * 2**-{s}")
            k = np.uint64(int(prev) % 2**64) + np.cumsum(D[c], dtype=np.uint64)  # mod 2**64
            k = k.view(np.int64)
            U[c] = np.ldexp(k.astype(np.float64), -s).view(np.uint64)
        for c in np.flatnonzero((modes >= _BASE) & (modes != FIXED)):
            mode, r = modes[c], refs[c]
            if mode in (INTEGRAL, PRODUCT):
                if not (0 <= r < w) or not _is_base(modes[r]):
                    raise CodecError(f"column {c}: {MODE_NAMES[mode].upper()} needs a base "
                                     f"reference column, got {r}")
                if mode == INTEGRAL:
                    U[c] = _integrate(S[c, 2], U[r].view(np.float64) * h, D[c])
                else:
                    k = mult[np.searchsorted(products, c)]
                    U[c] = (k * U[r].view(np.float64)).view(np.uint64) + D[c]
            else:
                if not (0 <= r < c):
                    raise CodecError(f"column {c}: COPY needs an earlier reference, got {r}")
                U[c] = (U[r] ^ _SIGN if mode == COPYNEG else U[r]) + D[c]
        ext = np.concatenate([S, U], axis=1)
        self._state = ext[:, -HISTORY:].copy()
        return np.ascontiguousarray(U.view(np.float64).T)


def _integrate(u_prev: np.uint64, step: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``x[k] = from_bits(bits(x[k-1] + step[k]) + d[k])`` from ``x[-1] = from_bits(u_prev)``.

    Stretches with ``d == 0`` (all of them, when the layout's pair holds) are sequential sums,
    which ``np.add.accumulate`` computes in order with the same roundings; the rows with a
    correction are done one by one."""
    n = len(d)
    x = np.empty(n)
    prev = np.array([u_prev], dtype=np.uint64).view(np.float64)[0]
    start = 0
    for k in [*np.flatnonzero(d).tolist(), n]:
        if k > start:
            seg = np.add.accumulate(np.concatenate(([prev], step[start:k])))[1:]
            x[start:k] = seg
            prev = seg[-1]
        if k < n:
            p = np.array([prev + step[k]])
            x[k] = (p.view(np.uint64) + d[k]).view(np.float64)[0]
            prev = x[k]
        start = k + 1
    return x.view(np.uint64)
