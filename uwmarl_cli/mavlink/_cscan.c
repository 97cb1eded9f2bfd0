/*
 * Byte-level tlog scanning: find every valid frame, check every CRC.
 *
 * A tlog record is an 8-byte big-endian microsecond timestamp followed by one MAVLink 1
 * (0xFE) or MAVLink 2 (0xFD) frame. The scanner follows frame lengths while they validate;
 * after a failure it slides one byte at a time until the next position that holds a
 * complete frame with a known message id and a correct CRC, so a valid frame next to
 * garbage is never lost. A MAVLink 2 frame whose CRC fails but matches the computation over
 * its untruncated payload (the header's length byte set to the message's full length, the
 * payload zero-padded) is a sender's quirk, not damage: some senders (rust-mavlink, as BlueOS
 * runs it) compute the CRC before the payload's trailing zeros are truncated on the way to
 * the log. Such frames are valid and listed apart. It is C rather than numba because it runs once per command and
 * numba's start-up (about 0.6 s) would dominate a whole `uwmarl ingest`.
 *
 * Python sees `scan`, `gather` and `crc_rows`; `uwmarl_cli.mavlink._scan` wraps them
 * with numpy.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define STX_V1 0xFE
#define STX_V2 0xFD
#define HEADER_V1 6  /* stx, len, seq, sysid, compid, msgid */
#define HEADER_V2 10 /* stx, len, incompat, compat, seq, sysid, compid, msgid (3 bytes) */
#define SIGNATURE 13
#define SIGNED 0x01
#define STAMP 8
#define MAX_GAP_US (3LL * 24 * 3600 * 1000000)
/* The longest record (a signed MAVLink 2 frame of 255 payload bytes) and how far past a record's
 * start the scanner may read to judge it: that record and the two it looks ahead to. */
#define MAX_RECORD (STAMP + HEADER_V2 + 255 + 2 + SIGNATURE)
#define LOOKAHEAD (3 * MAX_RECORD)

enum { VALID, QUIRK, NO_MAGIC, UNKNOWN_ID, BAD_CRC, INCOMPLETE };

static inline uint16_t crc_accumulate(uint8_t byte, uint16_t crc) {
    uint8_t tmp = byte ^ (uint8_t)(crc & 0xFF);
    tmp ^= (uint8_t)(tmp << 4);
    return (uint16_t)((crc >> 8) ^ ((uint16_t)tmp << 8) ^ ((uint16_t)tmp << 3) ^ (tmp >> 4));
}

static inline int64_t stamp_at(const uint8_t *buf, Py_ssize_t i) {
    uint64_t t = 0;
    for (int b = 0; b < STAMP; b++) t = (t << 8) | buf[i + b];
    return (int64_t)t;
}

typedef struct {
    const uint8_t *known;
    const uint8_t *crc_extra;
    const uint8_t *full_length; /* untruncated MAVLink 2 payload length, extensions included */
    Py_ssize_t n_ids;
} Dialect;

/* Classify the frame starting at p: outcome, and through the pointers its length and id. */
static int frame_at(const uint8_t *buf, Py_ssize_t n, Py_ssize_t p, const Dialect *d,
                    Py_ssize_t *flen_out, long *msgid_out) {
    Py_ssize_t header, length, flen;
    long msgid;
    *flen_out = 0;
    *msgid_out = -1;
    if (p >= n) return INCOMPLETE;
    if (buf[p] == STX_V2) {
        if (p + HEADER_V2 > n) return INCOMPLETE;
        /* Signing is the only incompatibility flag MAVLink 2 defines; pymavlink refuses others. */
        if (buf[p + 2] & ~SIGNED) return NO_MAGIC;
        length = buf[p + 1];
        msgid = (long)buf[p + 7] | ((long)buf[p + 8] << 8) | ((long)buf[p + 9] << 16);
        header = HEADER_V2;
        flen = HEADER_V2 + length + 2;
        if (buf[p + 2] & SIGNED) flen += SIGNATURE;
    } else if (buf[p] == STX_V1) {
        if (p + HEADER_V1 > n) return INCOMPLETE;
        length = buf[p + 1];
        msgid = buf[p + 5];
        header = HEADER_V1;
        flen = HEADER_V1 + length + 2;
    } else {
        return NO_MAGIC;
    }
    *flen_out = flen;
    *msgid_out = msgid;
    if (msgid >= d->n_ids || !d->known[msgid]) return UNKNOWN_ID;
    if (p + flen > n) return INCOMPLETE;
    uint16_t crc = 0xFFFF;
    Py_ssize_t end = p + header + length;
    for (Py_ssize_t k = p + 1; k < end; k++) crc = crc_accumulate(buf[k], crc);
    crc = crc_accumulate(d->crc_extra[msgid], crc);
    uint16_t wire_crc = (uint16_t)(buf[end] | (buf[end + 1] << 8));
    if (wire_crc == crc) return VALID;
    Py_ssize_t full = d->full_length[msgid];
    if (header != HEADER_V2 || length >= full) return BAD_CRC;
    crc = crc_accumulate((uint8_t)full, 0xFFFF);
    for (Py_ssize_t k = p + 2; k < end; k++) crc = crc_accumulate(buf[k], crc);
    for (Py_ssize_t k = length; k < full; k++) crc = crc_accumulate(0, crc);
    crc = crc_accumulate(d->crc_extra[msgid], crc);
    return wire_crc == crc ? QUIRK : BAD_CRC;
}

static inline int accepted(int outcome) { return outcome == VALID || outcome == QUIRK; }

static int frame_valid_at(const uint8_t *buf, Py_ssize_t n, Py_ssize_t p, const Dialect *d,
                          Py_ssize_t *flen) {
    long msgid;
    return accepted(frame_at(buf, n, p, d, flen, &msgid));
}

static PyObject *new_bytes(Py_ssize_t size, char **data) {
    PyObject *out = PyByteArray_FromStringAndSize(NULL, size);
    if (out != NULL) *data = PyByteArray_AS_STRING(out);
    return out;
}

/*
 * scan(buf, known, crc_extra, full_length, wanted, origin, stop, state)
 *     -> (rec, stamp, ids, meta, counts, stats, quirks)
 *
 * Scans one window of a file: `buf` holds the file's bytes from offset `origin`, and records
 * starting before `stop` are judged. `state` (int64, writable) carries the scan from one window
 * to the next, in file offsets: the next record start, the last trusted time, whether one is
 * trusted, whether the scan is in sync, where a damaged record's successor would start, and the
 * end of the last valid record. A window judges its records exactly as a scan of the whole file
 * would when `buf` reaches LOOKAHEAD bytes past `stop` (or the file's end), and starts at
 * least LOOKAHEAD bytes before `state`'s next record (or at the file's start). The last window
 * (its `buf` ends at the file's end and `stop` is there) also measures a cut-off tail.
 *
 * For the valid frames whose msgid is wanted, in file order: record offsets in `buf` (int64),
 * timestamps in µs (int64), msgids (int32) and meta rows (int32 sysid, compid, header
 * length, payload length); then counts[msgid] (int64) of every valid frame, stats
 * (int64) = bytes in valid records, bad CRCs, unknown ids, bytes of a cut-off last record,
 * valid frames, records dropped for a damaged timestamp; and for every frame valid only
 * by the sender's CRC quirk, an int32 row (sysid, compid, msgid). All are bytearrays.
 */
static PyObject *scan(PyObject *Py_UNUSED(self), PyObject *args) {
    Py_buffer vbuf, vknown, vcrc, vfull, vwanted, vstate;
    Py_ssize_t origin, stop;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*nnw*", &vbuf, &vknown, &vcrc, &vfull, &vwanted, &origin, &stop,
                          &vstate))
        return NULL;
    PyObject *result = NULL;
    PyObject *o_rec = NULL, *o_stamp = NULL, *o_ids = NULL, *o_meta = NULL, *o_counts = NULL, *o_stats = NULL,
             *o_quirks = NULL;
    const uint8_t *buf = vbuf.buf;
    const Py_ssize_t n = vbuf.len;
    const uint8_t *wanted = vwanted.buf;
    Dialect d = {vknown.buf, vcrc.buf, vfull.buf, vknown.len};
    if (vcrc.len < d.n_ids || vfull.len < d.n_ids || vwanted.len < d.n_ids) {
        PyErr_SetString(PyExc_ValueError, "known, crc_extra, full_length and wanted must have the same length");
        goto done;
    }
    if (vstate.len != 6 * (Py_ssize_t)sizeof(int64_t)) {
        PyErr_SetString(PyExc_ValueError, "state must hold six int64");
        goto done;
    }
    int64_t *state = vstate.buf;
    if (state[0] < origin || stop > origin + n) {
        PyErr_SetString(PyExc_ValueError, "the window must hold the next record and reach its stop");
        goto done;
    }
    Py_ssize_t cap = n / (STAMP + 8) + 1;
    int64_t *rec = malloc(cap * sizeof(int64_t));
    int64_t *stamp = malloc(cap * sizeof(int64_t));
    int32_t *ids = malloc(cap * sizeof(int32_t));
    int32_t *meta = malloc(cap * 4 * sizeof(int32_t));
    int32_t *quirks = malloc(cap * 3 * sizeof(int32_t));
    char *counts_data = NULL;
    o_counts = new_bytes(d.n_ids * (Py_ssize_t)sizeof(int64_t), &counts_data);
    if (!rec || !stamp || !ids || !meta || !quirks || !o_counts) {
        PyErr_NoMemory();
        goto free_work;
    }
    int64_t *counts = (int64_t *)counts_data;
    memset(counts, 0, d.n_ids * sizeof(int64_t));

    /* Offsets in buf from here on; `state` holds them as file offsets between windows. */
    Py_ssize_t k = 0, q = 0, i = state[0] - origin, expect = state[4] - origin, last_end = state[5] - origin;
    const Py_ssize_t end = stop - origin;
    int64_t good_bytes = 0, bad_crc = 0, bad_time = 0, unknown = 0, frames = 0;
    int64_t last_t = state[1];
    int have_ref = (int)state[2], in_sync = (int)state[3];

    Py_BEGIN_ALLOW_THREADS
    while (i < end && i + STAMP < n) {
        /* Where the record after a damaged one would start if the damaged one's length is
         * right: the scanner still slides through every byte in between (trusting no
         * length), but a damaged frame found there is counted too. */
        if (i == expect) in_sync = 1;
        Py_ssize_t flen;
        long msgid;
        int outcome = frame_at(buf, n, i + STAMP, &d, &flen, &msgid);
        int confirmed = 0;
        int64_t t = 0;
        if (accepted(outcome)) {
            t = stamp_at(buf, i);
            confirmed = have_ref && llabs(t - last_t) <= MAX_GAP_US;
            if (!confirmed) {
                /* The timestamp lies outside the CRC, and noise holds a CRC-valid MAVLink 1
                 * frame every few MB: a time far from the last trusted one must be confirmed
                 * by the next record, as a real clock jump is. Until a time is trusted (at
                 * the start of a file) a record stands unless the next two agree against it. */
                Py_ssize_t nxt = i + STAMP + flen, flen2;
                int next_valid = frame_valid_at(buf, n, nxt + STAMP, &d, &flen2);
                confirmed = next_valid && llabs(stamp_at(buf, nxt) - t) <= MAX_GAP_US;
                int odd;
                if (have_ref) {
                    odd = !confirmed;
                } else {
                    odd = 0;
                    if (next_valid && !confirmed) {
                        Py_ssize_t nn = nxt + STAMP + flen2, flen3;
                        odd = frame_valid_at(buf, n, nn + STAMP, &d, &flen3) &&
                              llabs(stamp_at(buf, nn) - stamp_at(buf, nxt)) <= MAX_GAP_US;
                    }
                }
                if (odd) {
                    if (in_sync) {
                        bad_time++;
                        i = nxt;
                        continue;
                    }
                    outcome = NO_MAGIC;
                }
            }
        }
        if (accepted(outcome)) {
            Py_ssize_t p = i + STAMP;
            if (confirmed) {
                last_t = t;
                have_ref = 1;
            }
            counts[msgid]++;
            frames++;
            good_bytes += STAMP + flen;
            int v2 = buf[p] == STX_V2;
            if (outcome == QUIRK) {
                quirks[3 * q + 0] = buf[p + 5];
                quirks[3 * q + 1] = buf[p + 6];
                quirks[3 * q + 2] = (int32_t)msgid;
                q++;
            }
            if (wanted[msgid]) {
                rec[k] = i;
                stamp[k] = t;
                ids[k] = (int32_t)msgid;
                meta[4 * k + 0] = v2 ? buf[p + 5] : buf[p + 3];
                meta[4 * k + 1] = v2 ? buf[p + 6] : buf[p + 4];
                meta[4 * k + 2] = v2 ? HEADER_V2 : HEADER_V1;
                meta[4 * k + 3] = buf[p + 1];
                k++;
            }
            i += STAMP + flen;
            last_end = i;
            in_sync = 1;
            continue;
        }
        if (in_sync) {
            if (outcome == BAD_CRC) {
                bad_crc++;
                expect = i + STAMP + flen;
            } else if (outcome == UNKNOWN_ID) {
                unknown++;
                expect = i + STAMP + flen;
            }
        }
        in_sync = 0;
        i++;
    }
    Py_END_ALLOW_THREADS

    /* What follows the last valid record is a cut-off record when it begins like one. (A last
     * valid record ending before this window is followed by more than a record of bytes.) */
    int64_t tail = 0;
    if (end == n && last_end >= 0 && last_end < n) {
        Py_ssize_t flen;
        long msgid;
        if (frame_at(buf, n, last_end + STAMP, &d, &flen, &msgid) == INCOMPLETE) tail = n - last_end;
    }
    char *p;
    if (!(o_rec = new_bytes(k * 8, &p))) goto free_work;
    memcpy(p, rec, k * 8);
    if (!(o_stamp = new_bytes(k * 8, &p))) goto free_work;
    memcpy(p, stamp, k * 8);
    if (!(o_ids = new_bytes(k * 4, &p))) goto free_work;
    memcpy(p, ids, k * 4);
    if (!(o_meta = new_bytes(k * 16, &p))) goto free_work;
    memcpy(p, meta, k * 16);
    if (!(o_stats = new_bytes(6 * 8, &p))) goto free_work;
    int64_t stats[6] = {good_bytes, bad_crc, unknown, tail, frames, bad_time};
    memcpy(p, stats, sizeof stats);
    if (!(o_quirks = new_bytes(q * 12, &p))) goto free_work;
    memcpy(p, quirks, q * 12);
    result = PyTuple_Pack(7, o_rec, o_stamp, o_ids, o_meta, o_counts, o_stats, o_quirks);
    int64_t next_state[6] = {origin + i, last_t, have_ref, in_sync, origin + expect, origin + last_end};
    memcpy(state, next_state, sizeof next_state);

free_work:
    free(rec);
    free(stamp);
    free(ids);
    free(meta);
    free(quirks);
done:
    Py_XDECREF(o_rec);
    Py_XDECREF(o_stamp);
    Py_XDECREF(o_ids);
    Py_XDECREF(o_meta);
    Py_XDECREF(o_counts);
    Py_XDECREF(o_stats);
    Py_XDECREF(o_quirks);
    PyBuffer_Release(&vbuf);
    PyBuffer_Release(&vknown);
    PyBuffer_Release(&vcrc);
    PyBuffer_Release(&vfull);
    PyBuffer_Release(&vwanted);
    PyBuffer_Release(&vstate);
    return result;
}

/* gather(buf, starts int64, lengths int32, width) -> rows of `width` bytes, zero-padded. */
static PyObject *gather(PyObject *Py_UNUSED(self), PyObject *args) {
    Py_buffer vbuf, vstarts, vlengths;
    Py_ssize_t width;
    if (!PyArg_ParseTuple(args, "y*y*y*n", &vbuf, &vstarts, &vlengths, &width)) return NULL;
    PyObject *out = NULL;
    Py_ssize_t rows = vstarts.len / 8;
    if (vlengths.len / 4 != rows || width < 0) {
        PyErr_SetString(PyExc_ValueError, "starts (int64) and lengths (int32) must match");
        goto done;
    }
    char *data;
    if (!(out = new_bytes(rows * width, &data))) goto done;
    memset(data, 0, rows * width);
    const int64_t *starts = vstarts.buf;
    const int32_t *lengths = vlengths.buf;
    const uint8_t *buf = vbuf.buf;
    for (Py_ssize_t r = 0; r < rows; r++) {
        Py_ssize_t m = lengths[r] < width ? lengths[r] : width;
        if (starts[r] < 0 || starts[r] + m > vbuf.len) {
            Py_CLEAR(out);
            PyErr_SetString(PyExc_IndexError, "payload outside the buffer");
            goto done;
        }
        memcpy(data + r * width, buf + starts[r], m);
    }
done:
    PyBuffer_Release(&vbuf);
    PyBuffer_Release(&vstarts);
    PyBuffer_Release(&vlengths);
    return out;
}

/* crc_rows(rows C-contiguous uint8 [n, width], ends int64, crc_extra) -> uint16 CRC per row,
 * over bytes 1 .. end-1 of the row (after the magic), then CRC_EXTRA. */
static PyObject *crc_rows(PyObject *Py_UNUSED(self), PyObject *args) {
    Py_buffer vrows, vends;
    int crc_extra;
    if (!PyArg_ParseTuple(args, "y*y*i", &vrows, &vends, &crc_extra)) return NULL;
    PyObject *out = NULL;
    Py_ssize_t n = vends.len / 8;
    if (n == 0 || vrows.len % n) {
        if (n == 0) out = PyByteArray_FromStringAndSize(NULL, 0);
        else PyErr_SetString(PyExc_ValueError, "rows must hold one row per end");
        goto done;
    }
    Py_ssize_t width = vrows.len / n;
    char *data;
    if (!(out = new_bytes(n * 2, &data))) goto done;
    uint16_t *crcs = (uint16_t *)data;
    const uint8_t *rows = vrows.buf;
    const int64_t *ends = vends.buf;
    for (Py_ssize_t r = 0; r < n; r++) {
        if (ends[r] > width) {
            Py_CLEAR(out);
            PyErr_SetString(PyExc_ValueError, "end beyond the row");
            goto done;
        }
        uint16_t crc = 0xFFFF;
        for (Py_ssize_t j = 1; j < ends[r]; j++) crc = crc_accumulate(rows[r * width + j], crc);
        crcs[r] = crc_accumulate((uint8_t)crc_extra, crc);
    }
done:
    PyBuffer_Release(&vrows);
    PyBuffer_Release(&vends);
    return out;
}

static PyMethodDef methods[] = {
    {"scan", scan, METH_VARARGS, "Find every valid record in a tlog buffer."},
    {"gather", gather, METH_VARARGS, "Copy payloads into zero-padded rows."},
    {"crc_rows", crc_rows, METH_VARARGS, "MAVLink X.25 CRC of each row of frames."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, .m_name = "_cscan", .m_doc = NULL, .m_size = -1, .m_methods = methods,
};

PyMODINIT_FUNC PyInit__cscan(void) {
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddIntConstant(m, "LOOKAHEAD", LOOKAHEAD) < 0) Py_CLEAR(m);
    return m;
}
