"""Compiled kernels of the log writer (numba, ``nogil``): the writer thread's work per block
runs here without the GIL, so the loop's thread is not held up by it.

* :func:`costs` and :func:`integral_costs` rank the predictors of ``twin.log.codec`` (bit
  lengths of residuals), :func:`choose_products` picks the PRODUCT columns and constants;
* :func:`encode_block` writes a tick block: header, column table, PRODUCT constants and
  byte planes of the residuals of the chosen predictors (:func:`residual_planes`);
* :func:`block_records` writes the MCAP Message records of a block's chunk: the ``/ticks``
  block, then for each published row its Foxglove-facing protobuf messages (templates of
  ``twin.log.fox`` with the row's doubles and timestamp filled in);
* :func:`message_indexes` writes the chunk's MessageIndex records;
* :func:`take_block` checks and copies a block handed over, and :func:`hand_over` hands
  one over from a compiled kernel of ticks (twin.log.handoff).

All arithmetic on bit patterns is uint64 with explicit ``np.uint64`` constants: numba turns a
mix of uint64 and int64 into float64.  The decoder (``codec.BlockDecoder``) is plain numpy,
an independent implementation, and the tests check the round trip bit for bit.
"""

from __future__ import annotations

import numpy as np

from twin._ccall import ccall_i64, load_acquire, store_release
from twin._jit import JIT_ENABLED, njit

from .handoff import HS_HANDED, HS_MAX_BLOCK, HS_N, HS_ON_DISK, HS_OPEN, HS_ROWS, HS_T_LAST

RAW, DELTA, DELTA2, DELTA3, INTEGRAL, COPY, COPYNEG, FIXED, PRODUCT = range(9)
HISTORY = 3
VERSION = 3  # the codec version written (twin.log.codec.VERSION)
MAX_SCALE = 1023  # FIXED: the largest s with 2**s a finite float64
_SIGN = np.uint64(1 << 63)
_ZERO = np.uint64(0)
_ONE = np.uint64(1)
_THREE = np.uint64(3)
_63 = np.uint64(63)
_52 = np.uint64(52)
_1022 = np.uint64(1022)
_FF = np.uint64(0xFF)
# Foxglove copies at float32 precision (see twin.log.fox.round_view): +half ulp, then the low
# 29 significand bits cleared; exponents all ones (inf, NaN) or reached by the carry are kept
_HALF29 = np.uint64(1 << 28)
_KEEP29 = np.uint64(0xFFFFFFFFE0000000)
_EXP = np.uint64(0x7FF0000000000000)
_7FF = np.uint64(0x7FF)
_MANT = np.uint64((1 << 52) - 1)
_IMPLICIT = np.uint64(1 << 52)


@njit(nogil=True)
def _zz(d):
    return (d << _ONE) ^ (_ZERO - (d >> _63))


@njit(nogil=True)
def _bitlen(r, f1, u1):
    """Bit length of r (uint64) from the exponent of float64(r) (f1, u1: one-element views)."""
    f1[0] = np.float64(r)
    e = u1[0] >> _52
    return np.int64(e - _1022) if e > _1022 else np.int64(0)


@njit(nogil=True)
def _residual(mode, U, ext, c, r, j, h, f1, u1, k):
    """Residual of column c at extended row j (>= HISTORY) under ``mode`` (reference r;
    PRODUCT: the constant k)."""
    u = U[c, j]
    if mode == RAW:
        return u
    if mode == DELTA:
        d = u - U[c, j - 1]
    elif mode == DELTA2:
        d = u - (U[c, j - 1] << _ONE) + U[c, j - 2]
    elif mode == DELTA3:
        d = u - _THREE * U[c, j - 1] + _THREE * U[c, j - 2] - U[c, j - 3]
    elif mode == INTEGRAL:
        f1[0] = ext[c, j - 1] + h * ext[r, j]
        d = u - u1[0]
    elif mode == COPY:
        d = u - U[r, j]
    elif mode == PRODUCT:
        f1[0] = k * ext[r, j]
        d = u - u1[0]
    else:  # COPYNEG
        d = u - (U[r, j] ^ _SIGN)
    return _zz(d)


@njit(nogil=True)
def fixed_scale(U, c, j0, j1, f1, u1):
    """FIXED: the smallest s (0..MAX_SCALE) such that every value of column c on extended
    rows j0..j1-1 is k * 2**-s with k an integer, |k| < 2**53, so that ``x * 2**s`` is
    exact both ways; -1 if there is none (an infinity, a NaN, -0.0 (k = 0 is +0.0), a
    subnormal, or a magnitude range over 53 bits)."""
    s = 0
    e_max = 0
    for j in range(j0, j1):
        u = U[c, j]
        if u == _ZERO:
            continue
        e = (u >> _52) & _7FF
        if u == _SIGN or e == _7FF or e == _ZERO:
            return -1
        mant = (u & _MANT) | _IMPLICIT
        tz = _bitlen(mant & (_ZERO - mant), f1, u1) - 1  # trailing zero bits
        need = 1075 - np.int64(e) - tz  # x = odd * 2**(e - 1075 + tz)
        if need > s:
            s = need
        if np.int64(e) > e_max:
            e_max = np.int64(e)
    if s > MAX_SCALE or e_max - 1022 + s > 53:  # |x| < 2**(e - 1022)
        return -1
    return s


@njit(nogil=True)
def _fixed_residual(ext, c, j, scale):
    """zz of the first difference of k = x * scale (exact: ``fixed_scale``), as uint64."""
    d = np.int64(ext[c, j] * scale) - np.int64(ext[c, j - 1] * scale)
    return np.uint64(2 * d) if d >= 0 else np.uint64(-2 * d - 1)


@njit(nogil=True)
def costs(ext, start, h, iq, iv, pc, pr, base, integ, copy, copyneg):
    """Sum of residual bit lengths over extended rows ``start..`` of: the four base modes
    and FIXED of every column (``base`` (5, w); FIXED -1 where it does not apply),
    INTEGRAL of columns ``iq`` with rates ``iv`` (``integ``; skipped if h is NaN), COPY and
    COPYNEG of the pairs (``pc``, ``pr``)."""
    U = ext.view(np.uint64)
    f1 = np.empty(1)
    u1 = f1.view(np.uint64)
    w, m = ext.shape
    for c in range(w):
        for mode in range(4):
            s = 0
            for j in range(start, m):
                s += _bitlen(_residual(mode, U, ext, c, 0, j, h, f1, u1, 0.0), f1, u1)
            base[mode, c] = s
        sc = fixed_scale(U, c, start - 1, m, f1, u1)
        if sc < 0:
            base[4, c] = -1
        else:
            scale = 2.0 ** sc
            s = 0
            for j in range(start, m):
                s += _bitlen(_fixed_residual(ext, c, j, scale), f1, u1)
            base[4, c] = s
    if h == h:
        for i in range(iq.shape[0]):
            s = 0
            for j in range(start, m):
                r = _residual(INTEGRAL, U, ext, iq[i], iv[i], j, h, f1, u1, 0.0)
                s += _bitlen(r, f1, u1)
            integ[i] = s
    for i in range(pc.shape[0]):
        s = 0
        t = 0
        for j in range(start, m):
            s += _bitlen(_residual(COPY, U, ext, pc[i], pr[i], j, h, f1, u1, 0.0), f1, u1)
            t += _bitlen(_residual(COPYNEG, U, ext, pc[i], pr[i], j, h, f1, u1, 0.0), f1, u1)
        copy[i] = s
        copyneg[i] = t


@njit(nogil=True)
def integral_costs(ext, start, h, iq, iv, out):
    """``out[i]``: sum of the INTEGRAL residual bit lengths of column ``iq[i]`` with rate
    column ``iv[i]`` and step ``h``, over extended rows ``start..``."""
    U = ext.view(np.uint64)
    f1 = np.empty(1)
    u1 = f1.view(np.uint64)
    for i in range(iq.shape[0]):
        s = 0
        for j in range(start, ext.shape[1]):
            r = _residual(INTEGRAL, U, ext, iq[i], iv[i], j, h, f1, u1, 0.0)
            s += _bitlen(r, f1, u1)
        out[i] = s


@njit(nogil=True)
def _product_cost(U, ext, c, r, j0, j1, k, f1, u1):
    """Sum of the PRODUCT residual bit lengths of column c as k times column r, rows j0..j1-1."""
    s = 0
    for j in range(j0, j1):
        s += _bitlen(_residual(PRODUCT, U, ext, c, r, j, 0.0, f1, u1, k), f1, u1)
    return s


@njit(nogil=True)
def _block_cost(U, ext, c, mode, r, h, f1, u1):
    """Sum of the residual bit lengths of column c over the block (rows HISTORY..) under
    ``mode`` (reference r) as ``residual_planes`` would code it (FIXED falls back to DELTA
    without a scale)."""
    m = ext.shape[1]
    s = 0
    if mode == FIXED:
        sc = fixed_scale(U, c, HISTORY - 1, m, f1, u1)
        if sc >= 0:
            scale = 2.0 ** sc
            for j in range(HISTORY, m):
                s += _bitlen(_fixed_residual(ext, c, j, scale), f1, u1)
            return s
        mode = DELTA
    for j in range(HISTORY, m):
        s += _bitlen(_residual(mode, U, ext, c, r, j, h, f1, u1, 0.0), f1, u1)
    return s


@njit(nogil=True)
def choose_products(ext, h, pc, pr, ulps, mode, ref, mult):
    """PRODUCT for column ``pc[i]`` as a constant times column ``pr[i]`` where it pays, in
    ``mode`` and ``ref`` (the predictors chosen so far) and ``mult`` (the constants).

    The constant: ``x / ref`` at the block's row (``HISTORY..``) of the largest finite
    non-zero reference, or one of the ``ulps`` floats on each side of it (for products in
    the normal range the exact factor is within an ulp of that quotient), the one with the
    smallest residuals over the whole block; finite and non-zero, so that a prediction is
    NaN only where the reference is.  PRODUCT is taken where its residuals over the block
    plus the 64 bits of its constant cost less than those of the predictor chosen so far,
    or where it is exact over the block and that predictor is a COPY (an equal copy is
    mostly a coincidence of the rows it was ranked on: two motors with the same kt and
    current, which the next blocks, coded with the same choice, do not keep).  The
    reference must be a base column (RAW..DELTA3, FIXED) for a decoder to resolve it."""
    U = ext.view(np.uint64)
    f1 = np.empty(1)
    u1 = f1.view(np.uint64)
    kb = np.empty(1)
    ku = kb.view(np.uint64)
    m = ext.shape[1]
    for i in range(pc.shape[0]):
        c, r = pc[i], pr[i]
        if not (mode[r] < INTEGRAL or mode[r] == FIXED):
            continue
        big = -1.0
        k0 = 0.0
        for j in range(HISTORY, m):
            x, v = ext[c, j], ext[r, j]
            if abs(x) < np.inf and abs(v) < np.inf and v != 0.0 and abs(v) > big:
                big = abs(v)
                k0 = x / v
        if not (abs(k0) < np.inf) or k0 == 0.0:
            continue
        kb[0] = k0
        u0 = ku[0]
        k_best, c_block = 0.0, -1
        for d in range(-ulps, ulps + 1):  # neighbours of k0 in magnitude, k0's sign
            ku[0] = u0 + np.uint64(d) if d >= 0 else u0 - np.uint64(-d)
            k = kb[0]
            if not (abs(k) < np.inf) or k == 0.0 or (k < 0.0) != (k0 < 0.0):
                continue
            cb = _product_cost(U, ext, c, r, HISTORY, m, k, f1, u1)
            if c_block < 0 or cb < c_block:
                k_best, c_block = k, cb
        if c_block < 0:
            continue
        rival = _block_cost(U, ext, c, mode[c], ref[c], h, f1, u1)
        if c_block + 64 < rival or (c_block == 0 and (mode[c] == COPY or mode[c] == COPYNEG)):
            mode[c] = PRODUCT
            ref[c] = r
            mult[c] = k_best


@njit(nogil=True)
def residual_planes(ext, mode, ref, h, mult, out, offset):
    """Column table, PRODUCT constants and byte planes of a block into ``out[offset:]``;
    returns the end.

    ``ext`` (w, HISTORY + n) holds the state rows then the block's rows, column-major.  A
    FIXED column takes its scale from this block (and the row before it), or DELTA if it
    has none (``fixed_scale``): the table says which.  ``mult[c]`` is the constant of a
    PRODUCT column c (ignored for the others)."""
    U = ext.view(np.uint64)
    f1 = np.empty(1)
    u1 = f1.view(np.uint64)
    w, m = ext.shape
    n = m - HISTORY
    res = np.empty((w, n), dtype=np.uint64)
    masks = np.zeros(w, dtype=np.uint8)
    for c in range(w):
        mc = mode[c]
        rc = ref[c]
        acc = _ZERO
        if mc == FIXED:
            rc = fixed_scale(U, c, HISTORY - 1, m, f1, u1)
            if rc < 0:
                mc = DELTA
        if mc == FIXED:
            scale = 2.0 ** rc
            for k in range(n):
                r = _fixed_residual(ext, c, k + HISTORY, scale)
                res[c, k] = r
                acc |= r
        else:
            for k in range(n):
                r = _residual(mc, U, ext, c, rc, k + HISTORY, h, f1, u1, mult[c])
                res[c, k] = r
                acc |= r
        mask = 0
        for p in range(8):
            if (acc >> np.uint64(8 * p)) & _FF:
                mask |= 1 << p
        masks[c] = mask
        q = offset + 4 * c  # table entry: mode u8, plane mask u8, reference u16
        out[q] = mc
        out[q + 1] = mask
        rr = rc if mc >= INTEGRAL else 0  # FIXED: the scale s
        out[q + 2] = rr & 0xFF
        out[q + 3] = (rr >> 8) & 0xFF
    pos = offset + 4 * w
    for c in range(w):  # the constants of the PRODUCT columns, in column order
        if out[offset + 4 * c] == PRODUCT:  # the table's (final) mode
            f1[0] = mult[c]
            for i in range(8):
                out[pos + i] = np.uint8((u1[0] >> np.uint64(8 * i)) & _FF)
            pos += 8
    for p in range(7, -1, -1):
        shift = np.uint64(8 * p)
        for c in range(w):
            if masks[c] & (1 << p):
                for k in range(n):
                    out[pos] = np.uint8((res[c, k] >> shift) & _FF)
                    pos += 1
    return pos


_MAGIC = np.frombuffer(b"TWTB", dtype=np.uint8)


@njit(nogil=True)
def encode_block(state, rows, mode, ref, h, mult, out, offset):
    """One tick block (``twin.log.codec`` layout) into ``out[offset:]``; returns its end.

    ``state`` (w, HISTORY): the last rows of the previous block, column-major, updated to
    this block's last rows."""
    n, w = rows.shape
    ext = np.empty((w, n + HISTORY))
    for c in range(w):
        for j in range(HISTORY):
            ext[c, j] = state[c, j]
        for k in range(n):
            ext[c, HISTORY + k] = rows[k, c]
    for i in range(4):
        out[offset + i] = _MAGIC[i]
    pos = _put(out, offset + 4, VERSION, 2)
    pos = _put(out, pos, w, 2)
    pos = _put(out, pos, n, 4)
    pos = _put(out, pos, 0, 4)
    hb = np.empty(1)
    hb[0] = h
    hu = hb.view(np.uint64)[0]
    for i in range(8):
        out[pos + i] = np.uint8((hu >> np.uint64(8 * i)) & _FF)
    end = residual_planes(ext, mode, ref, h, mult, out, pos + 8)
    for c in range(w):
        for j in range(HISTORY):
            state[c, j] = ext[c, n + j]
    return end


@njit(nogil=True)
def _put(out, pos, value, nbytes):
    """``value`` (int, >= 0) little-endian in ``nbytes`` bytes."""
    for i in range(nbytes):
        out[pos + i] = (value >> (8 * i)) & 0xFF
    return pos + nbytes


@njit(nogil=True)
def _varint_len(n):
    k = 1
    while n > 0x7F:
        n >>= 7
        k += 1
    return k


@njit(nogil=True)
def _varint(out, pos, n):
    while n > 0x7F:
        out[pos] = (n & 0x7F) | 0x80
        n >>= 7
        pos += 1
    out[pos] = n
    return pos + 1


@njit(nogil=True)
def _timestamp(out, pos, t_ns):
    """The Timestamp field 1 (seconds, nanos; zeros left out, as foxglove-sdk does)."""
    sec = t_ns // 1_000_000_000
    nsec = t_ns - sec * 1_000_000_000
    body = (1 + _varint_len(sec) if sec else 0) + (1 + _varint_len(nsec) if nsec else 0)
    out[pos] = 0x0A
    pos = _varint(out, pos + 1, body)
    if sec:
        out[pos] = 0x08
        pos = _varint(out, pos + 1, sec)
    if nsec:
        out[pos] = 0x10
        pos = _varint(out, pos + 1, nsec)
    return pos


@njit(nogil=True)
def _record_head(out, pos, size, cid, seq, t_ns):
    out[pos] = 0x05  # Message
    pos = _put(out, pos + 1, 22 + size, 8)
    pos = _put(out, pos, cid, 2)
    pos = _put(out, pos, seq, 4)
    pos = _put(out, pos, t_ns, 8)
    return _put(out, pos, t_ns, 8)


@njit(nogil=True)
def block_records(state, rows, mode, ref, h, mult, rate, last_k, ticks_cid, template, slot_off,
                  slot_col, bounds, n_topics, cids, seq, out, idx_cid, idx_t, idx_off):
    """The Message records of one block's chunk into ``out``; returns (bytes, messages).

    First the ``/ticks`` message (the block, encoded with :func:`encode_block`, at the time
    of its first row), then for each published row (the first of each 1/``rate`` interval:
    ``floor(t * rate + 1e-6)`` above ``last_k[0]``, which is updated) its Foxglove-facing
    messages: the template tails of ``twin.log.fox`` with the row's doubles (column
    ``slot_col[i]`` at byte ``slot_off[i]``) after the timestamp; tail k spans
    ``bounds[k]:bounds[k+1]``, the first ``n_topics`` are whole messages, the others the
    FrameTransform tails of one ``/tf`` message.

    Args:
        cids: channel of each topic, then of /tf (if there are frames).
        seq: per-channel sequence counters (indexed by channel id), updated.
        idx_*: channel, log time and offset of each message (for the message indexes).
    """
    t0 = np.int64(np.rint(rows[0, 0] * 1e9))
    end = encode_block(state, rows, mode, ref, h, mult, out, 31)
    _record_head(out, 0, end - 31, ticks_cid, seq[ticks_cid], t0)
    seq[ticks_cid] += 1
    idx_cid[0] = ticks_cid
    idx_t[0] = t0
    idx_off[0] = 0
    pos = end
    nmsg = 1
    if rate <= 0.0 or cids.shape[0] == 0:
        return pos, nmsg
    n_tails = bounds.shape[0] - 1
    row = np.empty(template.shape[0], dtype=np.uint8)
    ts = np.empty(24, dtype=np.uint8)
    vals = np.empty(1)
    vbytes = vals.view(np.uint8)
    vbits = vals.view(np.uint64)
    for i in range(rows.shape[0]):
        k = np.int64(np.floor(rows[i, 0] * rate + 1e-6))
        if k <= last_k[0]:
            continue
        last_k[0] = k
        row[:] = template
        for s in range(slot_off.shape[0]):
            vals[0] = rows[i, slot_col[s]]
            u = vbits[0]
            if (u & _EXP) != _EXP:
                r = (u + _HALF29) & _KEEP29
                if (r & _EXP) != _EXP:
                    vbits[0] = r
            o = slot_off[s]
            for b in range(8):
                row[o + b] = vbytes[b]
        tn = np.int64(np.rint(rows[i, 0] * 1e9))
        ts_len = _timestamp(ts, 0, tn)
        for k in range(n_topics):
            n = bounds[k + 1] - bounds[k]
            cid = cids[k]
            idx_cid[nmsg] = cid
            idx_t[nmsg] = tn
            idx_off[nmsg] = pos
            nmsg += 1
            pos = _record_head(out, pos, ts_len + n, cid, seq[cid], tn)
            seq[cid] += 1
            out[pos:pos + ts_len] = ts[:ts_len]
            pos += ts_len
            out[pos:pos + n] = row[bounds[k]:bounds[k + 1]]
            pos += n
        if n_tails > n_topics:
            size = 0
            for k in range(n_topics, n_tails):
                inner = ts_len + bounds[k + 1] - bounds[k]
                size += 1 + _varint_len(inner) + inner
            cid = cids[n_topics]
            idx_cid[nmsg] = cid
            idx_t[nmsg] = tn
            idx_off[nmsg] = pos
            nmsg += 1
            pos = _record_head(out, pos, size, cid, seq[cid], tn)
            seq[cid] += 1
            for k in range(n_topics, n_tails):
                inner = ts_len + bounds[k + 1] - bounds[k]
                out[pos] = 0x0A  # FrameTransforms.transforms (field 1, length-delimited)
                pos = _varint(out, pos + 1, inner)
                out[pos:pos + ts_len] = ts[:ts_len]
                pos += ts_len
                n = bounds[k + 1] - bounds[k]
                out[pos:pos + n] = row[bounds[k]:bounds[k + 1]]
                pos += n
    return pos, nmsg


@njit(nogil=True)
def message_indexes(idx_cid, idx_t, idx_off, nmsg, base, out, chan_off, counts, span):
    """The MessageIndex records of a chunk (one per channel with messages, by channel id,
    entries in file order) into ``out``; returns their length.  Per channel c (< the size
    of ``counts``): ``counts[c]`` messages, ``chan_off[c]`` the file offset of its record
    (``base`` + its position; -1 if none).  ``span``: the first and last log time."""
    counts[:] = 0
    lo = idx_t[0]
    hi = idx_t[0]
    for i in range(nmsg):
        counts[idx_cid[i]] += 1
        lo = min(lo, idx_t[i])
        hi = max(hi, idx_t[i])
    span[0] = lo
    span[1] = hi
    pos = 0
    for c in range(counts.shape[0]):
        chan_off[c] = -1
        if counts[c] == 0:
            continue
        chan_off[c] = base + pos
        body = 16 * counts[c]
        out[pos] = 0x07  # MessageIndex
        pos = _put(out, pos + 1, 2 + 4 + body, 8)
        pos = _put(out, pos, c, 2)
        pos = _put(out, pos, body, 4)
        for i in range(nmsg):
            if idx_cid[i] == c:
                pos = _put(out, pos, idx_t[i], 8)
                pos = _put(out, pos, idx_off[i], 8)
    return pos


@njit(nogil=True)
def take_block(rows, block, t_last, max_block):
    """Copy ``rows`` (n, w) into ``block`` if their times (column 0) are in order: the first
    >= ``t_last``, non-decreasing, the last at most ``max_block`` after the first (NaN
    fails); True if copied.  ``RunLogger.write_block``'s checks and copy in one call: the
    same numpy steps from Python cost 16 us (checks) and 11 us (copy) a block right after a
    compiled block of ticks, the interpreter's code and data cold (the checks 2.6 us warm)."""
    n = rows.shape[0]
    t0 = rows[0, 0]
    if not (t0 >= t_last and rows[n - 1, 0] - t0 <= max_block):
        return False
    for k in range(1, n):
        if not (rows[k, 0] >= rows[k - 1, 0]):
            return False
    for k in range(n):
        for c in range(rows.shape[1]):
            block[k, c] = rows[k, c]
    return True


@njit(nogil=True)
def hand_over(rows, buffer, hs, wake):
    """Hand ``rows`` (n, w) to the writer thread from a compiled kernel (the protocol of
    twin.log.handoff): if no block is in flight and the logger is open, the rows checked
    and copied into ``buffer`` (:func:`take_block`), the counters, then the wake-up byte
    (``write(2)``).  Returns True if handed over; False leaves the counters as they were
    (the buffer too, unless the wake-up failed: it is free then), for Python's
    ``write_block`` to hand the rows over (it waits, grows the buffer, and names what is
    wrong with them)."""
    n = rows.shape[0]
    if hs[HS_OPEN] == 0.0 or n > buffer.shape[0] or load_acquire(hs, HS_ON_DISK) != hs[HS_HANDED]:
        return False
    if rows.shape[1] != buffer.shape[1] or not take_block(rows, buffer[:n], hs[HS_T_LAST],
                                                          hs[HS_MAX_BLOCK]):
        return False
    t_last, handed, n_was = hs[HS_T_LAST], hs[HS_HANDED], hs[HS_N]
    hs[HS_N] = n
    hs[HS_T_LAST] = rows[n - 1, 0]
    hs[HS_ROWS] += n
    store_release(hs, HS_HANDED, handed + 1.0)  # the block, then the count, then the byte
    if ccall_i64(wake[2], (wake[0], wake[1], 1)) != 1:
        # no byte, so the writer never looks at it: the counters taken back (the buffer,
        # free, holds these rows now; Python's write_block copies them again, and its
        # os.write raises the reason)
        hs[HS_ROWS] -= n
        hs[HS_T_LAST] = t_last
        hs[HS_N] = n_was
        store_release(hs, HS_HANDED, handed)
        return False
    return True


def _quiet(fn):
    """With NUMBA_DISABLE_JIT=1 the kernels run as Python on numpy scalars, where the uint64
    wrap-around they rely on warns; compiled code does not."""
    import functools

    @functools.wraps(fn)
    def call(*args):
        with np.errstate(all="ignore"):
            return fn(*args)

    return call


if not JIT_ENABLED:
    for _name in ("costs", "integral_costs", "choose_products", "residual_planes", "encode_block",
                  "block_records", "message_indexes", "take_block", "hand_over"):
        globals()[_name] = _quiet(globals()[_name])
    del _name
