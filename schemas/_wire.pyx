# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The compiled codec of the sensor chains' messages (tlog.v1 DraughtPins,
StrainLinks, Potentiometers, Encoders, FuelMeter): the Protobuf wire format
written and read directly, byte for byte what the protobuf package makes.

The reference is the plain-Python codec in ``schemas.codec`` (``block_to_msg``,
``msg_to_block``); ``schemas.codec.encode_block`` and ``decode_values`` use
this module when it is built and fall back to the reference whenever it
returns None: a payload it does not read in the canonical layout (unknown or
repeated fields, unpacked repeats, anything malformed) or a block whose arrays
are not the plain dtypes. So it only ever decides the common case, and the
reference decides (and reports) everything else.
"""

from libc.stdint cimport int64_t, uint64_t, uint32_t, uint8_t
from libc.string cimport memcpy
from libc.stdlib cimport malloc, free
from cpython.bytes cimport PyBytes_FromStringAndSize, PyBytes_AS_STRING, PyBytes_GET_SIZE
from cpython.unicode cimport PyUnicode_DecodeUTF8

import numpy as np

cdef extern from "Python.h":
    const char* PyUnicode_AsUTF8AndSize(object, Py_ssize_t*) except NULL

# at most this many channel slots in one chain's message (Encoders has five)
DEF MAX_SLOTS = 8
# field numbers a chain's layout may name
DEF MAX_FIELD = 16

_INTS = (int, np.integer)
_empty = np.empty
_zeros = np.zeros
_f64 = np.float64
_u32 = np.uint32


# --- writing -----------------------------------------------------------------------

cdef inline int vsize(uint64_t v) noexcept nogil:
    cdef int n = 1
    while v >= 0x80:
        v >>= 7
        n += 1
    return n


cdef inline uint8_t* put_varint(uint8_t* p, uint64_t v) noexcept nogil:
    while v >= 0x80:
        p[0] = <uint8_t>(v | 0x80)
        p += 1
        v >>= 7
    p[0] = <uint8_t>v
    return p + 1


cdef inline uint64_t zigzag(int64_t v) noexcept nogil:
    return (<uint64_t>v << 1) ^ <uint64_t>(v >> 63)


cdef inline Py_ssize_t len_field_size(Py_ssize_t payload) noexcept nogil:
    """Bytes of a length-delimited field (tag < 16) of ``payload`` bytes, 0 when empty."""
    if payload == 0:
        return 0
    return 1 + vsize(<uint64_t>payload) + payload


cdef inline uint8_t* put_bytes(uint8_t* p, int fno, const char* s, Py_ssize_t n) noexcept nogil:
    if n == 0:
        return p
    p[0] = <uint8_t>((fno << 3) | 2)
    p = put_varint(p + 1, <uint64_t>n)
    memcpy(p, s, n)
    return p + n


cdef inline uint8_t* put_double(uint8_t* p, int fno, double v) noexcept nogil:
    cdef uint64_t bits
    memcpy(&bits, &v, 8)
    if bits == 0:  # proto3 leaves a zero out; -0.0 is not zero bits, and is written
        return p
    p[0] = <uint8_t>((fno << 3) | 1)
    memcpy(p + 1, &bits, 8)  # little-endian machines only (setup.py builds on them)
    return p + 9


cdef inline uint8_t* put_float(uint8_t* p, int fno, float v) noexcept nogil:
    cdef uint32_t bits
    memcpy(&bits, &v, 4)
    if bits == 0:
        return p
    p[0] = <uint8_t>((fno << 3) | 5)
    memcpy(p + 1, &bits, 4)
    return p + 5


cdef inline uint8_t* put_uvarint_field(uint8_t* p, int fno, uint64_t v) noexcept nogil:
    if v == 0:
        return p
    p[0] = <uint8_t>(fno << 3)
    return put_varint(p + 1, v)


cdef class _Chan:
    """One channel's parts while a block is written."""
    cdef object name_o, unit_o, raw_unit_o, counts_o, value_o, flags_o
    cdef const char* name
    cdef const char* unit
    cdef const char* raw_unit
    cdef Py_ssize_t name_n, unit_n, raw_unit_n
    cdef double scale, offset
    cdef const int64_t[::1] counts
    cdef const double[::1] value
    cdef const uint32_t[::1] flags
    cdef bint has_flags
    cdef Py_ssize_t n_counts, n_values, n_flagged
    cdef Py_ssize_t counts_bytes, idx_bytes, bits_bytes, size
    cdef int fno


cdef _Chan _chan(int fno, str name, object c, bint unflagged):
    cdef _Chan k = _Chan()
    cdef Py_ssize_t i
    cdef uint32_t f
    k.fno = fno
    k.name_o = name
    k.unit_o = c.unit
    k.raw_unit_o = c.raw_unit
    k.name = PyUnicode_AsUTF8AndSize(k.name_o, &k.name_n)
    k.unit = PyUnicode_AsUTF8AndSize(k.unit_o, &k.unit_n)
    k.raw_unit = PyUnicode_AsUTF8AndSize(k.raw_unit_o, &k.raw_unit_n)
    k.scale = <double>c.raw_scale
    k.offset = <double>c.raw_offset
    k.counts_o = c.counts
    k.value_o = c.value
    k.counts = k.counts_o
    k.value = k.value_o
    k.n_counts = k.counts.shape[0]
    k.n_values = k.value.shape[0]
    k.counts_bytes = 0
    for i in range(k.n_counts):
        k.counts_bytes += vsize(zigzag(k.counts[i]))
    k.has_flags = False
    k.n_flagged = 0
    k.idx_bytes = 0
    k.bits_bytes = 0
    if not unflagged:
        k.flags_o = c.flags
        k.flags = k.flags_o
        k.has_flags = True
        for i in range(k.flags.shape[0]):
            f = k.flags[i]
            if f != 0:
                k.n_flagged += 1
                k.idx_bytes += vsize(<uint64_t>i)
                k.bits_bytes += vsize(<uint64_t>f)
    k.size = (
        len_field_size(k.name_n) + len_field_size(k.unit_n) + len_field_size(k.raw_unit_n)
        + (0 if _zero64(k.scale) else 9) + (0 if _zero64(k.offset) else 9)
        + len_field_size(k.counts_bytes) + len_field_size(4 * k.n_values)
        + len_field_size(k.idx_bytes) + len_field_size(k.bits_bytes)
    )
    return k


cdef inline bint _zero64(double v) noexcept nogil:
    cdef uint64_t bits
    memcpy(&bits, &v, 8)
    return bits == 0


cdef uint8_t* _put_chan(uint8_t* p, _Chan k) noexcept:
    cdef Py_ssize_t i
    cdef uint32_t f
    cdef float v
    p[0] = <uint8_t>((k.fno << 3) | 2)
    p = put_varint(p + 1, <uint64_t>k.size)
    p = put_bytes(p, 1, k.name, k.name_n)
    p = put_bytes(p, 2, k.unit, k.unit_n)
    p = put_bytes(p, 3, k.raw_unit, k.raw_unit_n)
    p = put_double(p, 4, k.scale)
    p = put_double(p, 5, k.offset)
    if k.counts_bytes:
        p[0] = <uint8_t>((6 << 3) | 2)
        p = put_varint(p + 1, <uint64_t>k.counts_bytes)
        for i in range(k.n_counts):
            p = put_varint(p, zigzag(k.counts[i]))
    if k.n_values:
        p[0] = <uint8_t>((7 << 3) | 2)
        p = put_varint(p + 1, <uint64_t>(4 * k.n_values))
        for i in range(k.n_values):
            v = <float>k.value[i]  # the same C conversion protobuf makes of a double for a float field
            memcpy(p, &v, 4)
            p += 4
    if k.n_flagged:
        p[0] = <uint8_t>((8 << 3) | 2)
        p = put_varint(p + 1, <uint64_t>k.idx_bytes)
        for i in range(k.flags.shape[0]):
            if k.flags[i] != 0:
                p = put_varint(p, <uint64_t>i)
        p[0] = <uint8_t>((9 << 3) | 2)
        p = put_varint(p + 1, <uint64_t>k.bits_bytes)
        for i in range(k.flags.shape[0]):
            f = k.flags[i]
            if f != 0:
                p = put_varint(p, <uint64_t>f)
    return p


def encode_chain(object b, tuple fields, int extra_fno, double extra):
    """A chain block's message as bytes: ``fields`` is ((channel, field number), ...)
    in field order; ``extra_fno`` the field of the chain's supply or excitation
    float (0: none), written when ``extra`` is not NaN. None when the block's
    arrays are not int64 counts, float64 values and uint32 flags, C-contiguous."""
    cdef list chans = []
    cdef _Chan k
    cdef dict channels = b.channels
    cdef bint unflagged = b.flagged is False
    cdef object tractor_o = b.tractor
    cdef object source_o = b.source
    cdef Py_ssize_t tractor_n, source_n, head, total, i
    cdef const char* tractor
    cdef const char* source
    cdef uint64_t seq
    cdef int64_t t0, period
    cdef uint32_t n
    cdef float xf = <float>extra
    cdef uint32_t xbits
    cdef bint has_extra
    cdef uint8_t* p
    cdef uint8_t* start
    cdef bytes out
    memcpy(&xbits, &xf, 4)
    # NaN: not measured, left out; a zero is left out by proto3 (a -0.0 is not zero bits)
    has_extra = extra_fno != 0 and extra == extra and xbits != 0
    try:
        for x in (b.seq, b.t0_ns, b.period_ns, b.n):
            if type(x) is bool or not isinstance(x, _INTS):
                return None  # the reference refuses a float or a bool in an integer field
        if b.n < 0 or b.n > 0xFFFFFFFF or b.seq < 0:
            return None
        tractor = PyUnicode_AsUTF8AndSize(tractor_o, &tractor_n)
        source = PyUnicode_AsUTF8AndSize(source_o, &source_n)
        seq = <uint64_t>b.seq
        t0 = <int64_t>b.t0_ns
        period = <int64_t>b.period_ns
        n = <uint32_t>b.n
        for ch, fno in fields:
            c = channels.get(ch)
            if c is not None:
                if c.counts is None or c.value is None:
                    return None  # a memoryview takes None as empty; the reference refuses it
                chans.append(_chan(fno, ch, c, unflagged))
    except (ValueError, TypeError, BufferError, OverflowError):
        # not the plain dtypes, a number out of its field's range, a str without UTF-8 (or not a str): the reference
        return None
    head = (
        len_field_size(tractor_n) + (0 if seq == 0 else 1 + vsize(seq))
        + (0 if t0 == 0 else 1 + vsize(<uint64_t>t0)) + (0 if period == 0 else 1 + vsize(<uint64_t>period))
        + (0 if n == 0 else 1 + vsize(n)) + len_field_size(source_n)
    )
    total = 1 + vsize(<uint64_t>head) + head
    for k in chans:
        total += 1 + vsize(<uint64_t>k.size) + k.size
    if has_extra:
        total += 5
    out = PyBytes_FromStringAndSize(NULL, total)
    start = <uint8_t*>PyBytes_AS_STRING(out)
    p = start
    p[0] = (1 << 3) | 2  # the header, always there (the reference touches it)
    p = put_varint(p + 1, <uint64_t>head)
    p = put_bytes(p, 1, tractor, tractor_n)
    p = put_uvarint_field(p, 2, seq)
    p = put_uvarint_field(p, 3, <uint64_t>t0)
    p = put_uvarint_field(p, 4, <uint64_t>period)
    p = put_uvarint_field(p, 5, n)
    p = put_bytes(p, 6, source, source_n)
    # the channels and the float in field-number order, as protobuf writes them
    for k in chans:
        if has_extra and extra_fno < k.fno:
            p = put_float(p, extra_fno, xf)
            has_extra = False
        p = _put_chan(p, k)
    if has_extra:
        p = put_float(p, extra_fno, xf)
    assert p - start == total
    return out


# --- reading -----------------------------------------------------------------------

cdef struct Reader:
    const uint8_t* p
    const uint8_t* end
    bint bad


cdef inline uint64_t get_varint(Reader* r) noexcept nogil:
    cdef uint64_t v = 0
    cdef int shift = 0
    cdef uint8_t b
    while True:
        if r.p >= r.end or shift > 63:
            r.bad = True
            return 0
        b = r.p[0]
        r.p += 1
        if shift == 63 and b > 1:
            r.bad = True  # past 64 bits
            return 0
        v |= (<uint64_t>(b & 0x7F)) << shift
        if b < 0x80:
            return v
        shift += 7


cdef inline uint64_t get_tag(Reader* r) noexcept nogil:
    """A field's tag: at most 5 bytes and 32 bits, as upb reads it."""
    cdef const uint8_t* at = r.p
    cdef uint64_t t = get_varint(r)
    if r.p - at > 5 or t > <uint64_t>0xFFFFFFFF:
        r.bad = True
    return t


cdef inline Py_ssize_t get_len(Reader* r) noexcept nogil:
    """A length prefix: at most 5 bytes and below 2**31 (upb's limits), within what is left."""
    cdef const uint8_t* at = r.p
    cdef uint64_t n = get_varint(r)
    if r.bad or r.p - at > 5 or n >= <uint64_t>0x7FFFFFFF or n > <uint64_t>(r.end - r.p):
        r.bad = True
        return 0
    return <Py_ssize_t>n


cdef inline bint next_field(Reader* r, int last, unsigned int* seen, int* fno, int* wt) noexcept nogil:
    """The next field's number and wire type; False on a bad tag, a number
    outside 1..``last``, or one seen before (protobuf merges a repeat: the
    reference reads that)."""
    cdef uint64_t tag = get_tag(r)
    if r.bad:
        return False
    fno[0] = <int>(tag >> 3)
    wt[0] = <int>(tag & 7)
    if fno[0] < 1 or fno[0] > last or (seen[0] >> fno[0]) & 1:
        return False
    seen[0] |= 1u << fno[0]
    return True


cdef inline bint utf8_ok(const uint8_t* s, Py_ssize_t n):
    cdef Py_ssize_t i
    for i in range(n):
        if s[i] >= 0x80:
            try:
                PyUnicode_DecodeUTF8(<const char*>s, n, "strict")
            except UnicodeDecodeError:
                return False
            return True
    return True


cdef inline bint packed_varints(const uint8_t* s, Py_ssize_t n, Py_ssize_t* count, uint64_t limit) noexcept nogil:
    """Walk a packed run of varints; False when one is malformed or above ``limit``."""
    cdef Reader r
    cdef uint64_t v
    r.p = s
    r.end = s + n
    r.bad = False
    count[0] = 0
    while r.p < r.end:
        v = get_varint(&r)
        if r.bad or v > limit:
            return False
        count[0] += 1
    return True


cdef struct Chan:
    const uint8_t* values
    Py_ssize_t n_values
    const uint8_t* idx
    Py_ssize_t idx_n
    Py_ssize_t n_idx
    const uint8_t* bits
    Py_ssize_t bits_n
    Py_ssize_t n_bits


cdef bint read_chan(const uint8_t* s, Py_ssize_t n, Chan* c):
    cdef Reader r
    cdef int fno, wt
    cdef Py_ssize_t ln, cnt
    cdef unsigned int seen = 0
    r.p = s
    r.end = s + n
    r.bad = False
    c.values = NULL
    c.n_values = 0
    c.n_idx = 0
    c.n_bits = 0
    while r.p < r.end:
        if not next_field(&r, 9, &seen, &fno, &wt):
            return False
        if fno == 4 or fno == 5:
            if wt != 1 or r.end - r.p < 8:
                return False
            r.p += 8
            continue
        if wt != 2:
            return False
        ln = get_len(&r)
        if r.bad:
            return False
        if fno <= 3:
            if not utf8_ok(r.p, ln):
                return False
        elif fno == 6:
            if not packed_varints(r.p, ln, &cnt, 0xFFFFFFFFFFFFFFFF):
                return False
        elif fno == 7:
            if ln % 4:
                return False
            c.values = r.p
            c.n_values = ln // 4
        elif fno == 8:
            if not packed_varints(r.p, ln, &c.n_idx, 0xFFFFFFFF):
                return False
            c.idx = r.p
            c.idx_n = ln
        else:
            if not packed_varints(r.p, ln, &c.n_bits, 0xFFFFFFFF):
                return False
            c.bits = r.p
            c.bits_n = ln
        r.p += ln
    return True


cdef struct Parsed:
    uint64_t seq, t0, period, n
    const uint8_t* tractor
    const uint8_t* source
    Py_ssize_t tractor_n, source_n
    float extra
    int n_present
    int present[MAX_SLOTS]
    Chan chans[MAX_SLOTS]


cdef bint parse(bytes payload, const uint8_t[::1] layout, Parsed* out):
    """Read and check a whole chain message in the canonical layout into
    ``out`` (pointers into ``payload``); False for anything else."""
    cdef const uint8_t* s = <const uint8_t*>PyBytes_AS_STRING(payload)
    cdef Reader r
    cdef uint64_t v
    cdef int fno, wt, kind, slot, last
    cdef Py_ssize_t ln, i
    cdef unsigned int seen = 0
    cdef const uint8_t* head = NULL
    cdef Py_ssize_t head_n = 0
    cdef const uint8_t* chan_at[MAX_SLOTS]
    cdef Py_ssize_t chan_n[MAX_SLOTS]
    cdef Chan* c
    out.seq = out.t0 = out.period = out.n = 0
    out.tractor = out.source = NULL
    out.tractor_n = out.source_n = 0
    out.extra = 0.0
    out.n_present = 0
    r.p = s
    r.end = s + PyBytes_GET_SIZE(payload)
    r.bad = False
    for i in range(MAX_SLOTS):
        chan_at[i] = NULL
    last = <int>min(MAX_FIELD, layout.shape[0]) - 1
    while r.p < r.end:
        if not next_field(&r, last, &seen, &fno, &wt):
            return False
        kind = layout[fno]
        if kind == 2:
            if wt != 5 or r.end - r.p < 4:
                return False
            memcpy(&out.extra, r.p, 4)
            r.p += 4
            continue
        if wt != 2 or kind == 0:
            return False
        ln = get_len(&r)
        if r.bad:
            return False
        if kind == 1:
            head = r.p
            head_n = ln
        elif 16 <= kind < 16 + MAX_SLOTS:
            chan_at[kind - 16] = r.p
            chan_n[kind - 16] = ln
        else:
            return False
        r.p += ln
    if not (seen & 2):
        return False  # no header: the reference reads it as zeros
    # the header
    r.p = head
    r.end = head + head_n
    seen = 0
    while r.p < r.end:
        if not next_field(&r, 6, &seen, &fno, &wt):
            return False
        if fno == 1 or fno == 6:
            if wt != 2:
                return False
            ln = get_len(&r)
            if r.bad or not utf8_ok(r.p, ln):
                return False
            if fno == 1:
                out.tractor, out.tractor_n = r.p, ln
            else:
                out.source, out.source_n = r.p, ln
            r.p += ln
            continue
        if wt != 0:
            return False
        v = get_varint(&r)
        if r.bad:
            return False
        if fno == 2:
            out.seq = v
        elif fno == 3:
            out.t0 = v
        elif fno == 4:
            out.period = v
        else:
            if v > 0xFFFFFFFF:
                return False
            out.n = v
    # the channels, in slot order
    for slot in range(MAX_SLOTS):
        if chan_at[slot] == NULL:
            continue
        c = &out.chans[out.n_present]
        if not read_chan(chan_at[slot], chan_n[slot], c):
            return False
        if <uint64_t>c.n_values != out.n:
            return False  # the reference names the count
        if c.n_idx and c.n_idx != c.n_bits:
            return False
        out.present[out.n_present] = slot
        out.n_present += 1
    return True


def decode_values(bytes payload not None, const uint8_t[::1] layout):
    """What the controller takes of a chain's message: (tractor, seq, t0_ns,
    period_ns, n_samples, source, the chain's float (0.0 when absent), the
    slots present in slot order, every present channel's values in one float64
    array, and each present channel's dense flag words or None). ``layout[f]``
    says what field f holds: 1 the header, 2 the chain's float, 16 + slot a
    channel, 0 nothing. None for anything not in the canonical layout."""
    cdef Parsed m
    cdef Py_ssize_t i, j, n
    cdef int k
    cdef double[::1] every_v
    cdef uint32_t[::1] fl
    cdef float f
    cdef Reader ri, rb
    cdef uint64_t at, word
    if not parse(payload, layout, &m):
        return None
    n = <Py_ssize_t>m.n
    every = _empty(m.n_present * n, dtype=_f64)
    every_v = every
    flags = []
    j = 0
    for k in range(m.n_present):
        for i in range(n):
            memcpy(&f, m.chans[k].values + 4 * i, 4)
            every_v[j] = <double>f
            j += 1
        if m.chans[k].n_idx:
            a = _zeros(n, dtype=_u32)
            fl = a
            ri.p, ri.end, ri.bad = m.chans[k].idx, m.chans[k].idx + m.chans[k].idx_n, False
            rb.p, rb.end, rb.bad = m.chans[k].bits, m.chans[k].bits + m.chans[k].bits_n, False
            for i in range(m.chans[k].n_idx):
                at = get_varint(&ri)
                word = get_varint(&rb)
                if at < m.n:
                    fl[at] = <uint32_t>word  # a later index wins, as numpy's assignment does
            flags.append(a)
        else:
            flags.append(None)
    return (
        PyUnicode_DecodeUTF8(<const char*>m.tractor, m.tractor_n, "strict") if m.tractor_n else "",
        m.seq,
        <int64_t>m.t0,
        <int64_t>m.period,
        n,
        PyUnicode_DecodeUTF8(<const char*>m.source, m.source_n, "strict") if m.source_n else "",
        <double>m.extra,
        tuple([m.present[k] for k in range(m.n_present)]),
        every,
        flags,
    )


def stamp(bytes payload not None, const uint8_t[::1] layout):
    """(seq, t0_ns) of a chain's message that is whole and valid in the
    canonical layout (the checks of ``decode_values``, nothing built): what
    the recorder needs of it. None for anything else."""
    cdef Parsed m
    if not parse(payload, layout, &m):
        return None
    return m.seq, <int64_t>m.t0
