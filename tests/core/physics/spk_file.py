"""Write a small SPK (DAF) kernel with one type-2 (Chebyshev position) segment, for tests of SPK-read bodies.

The layout is that of the NAIF DAF and SPK required reading: a file record ('DAF/SPK', ND = 2, NI = 6,
little-endian), one summary record and one name record, then the segment's records
[MID, RADIUS, x coefficients, y coefficients, z coefficients] and its trailer [INIT, INTLEN, RSIZE, N].
jplephem's own DAF.add_array places the array and its summary; jplephem.spk.SPK reads it back.
"""

import struct

import numpy as np
from jplephem.daf import DAF, FTPSTR

SECONDS_PER_DAY = 86400.0
J2000_JD = 2451545.0


def _empty_daf(path):
    record = struct.pack("<8sII60sIII8s603s28s297s", b"DAF/SPK ", 2, 6, b"gaiarel test kernel".ljust(60), 2, 2,
                         3 * 128 + 1, b"LTL-IEEE", b"\0" * 603, FTPSTR, b"\0" * 297)
    with open(path, "wb") as handle:
        handle.write(record + struct.pack("<ddd", 0.0, 0.0, 0.0).ljust(1024, b"\0") + b" " * 1024)


def write_type2_kernel(path, position_km, target, center, start_jd, end_jd, interval_days=8.0, degree=12,
                       data_type=2):
    """An SPK at `path` holding `target` relative to `center` (NAIF codes, frame J2000 = ICRF) over
    start_jd..end_jd: Chebyshev fits of `position_km(t_jd) -> (N, 3)` on intervals of `interval_days`.
    `data_type` labels the segment (another number than 2 makes a segment jplephem cannot read)."""
    n_intervals = int(np.ceil((end_jd - start_jd) / interval_days))
    radius_s = 0.5 * interval_days * SECONDS_PER_DAY
    nodes = np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1))  # Chebyshev nodes in [-1, 1]
    records = []
    for k in range(n_intervals):
        mid_s = (start_jd - J2000_JD + (k + 0.5) * interval_days) * SECONDS_PER_DAY
        xyz = position_km(J2000_JD + (mid_s + nodes * radius_s) / SECONDS_PER_DAY)
        coefficients = [np.polynomial.chebyshev.chebfit(nodes, xyz[:, axis], degree) for axis in range(3)]
        records.append(np.concatenate([[mid_s, radius_s], *coefficients]))
    init_s = (start_jd - J2000_JD) * SECONDS_PER_DAY
    trailer = [init_s, 2 * radius_s, 2 + 3 * (degree + 1), n_intervals]
    _empty_daf(path)
    with open(path, "r+b") as handle:
        daf = DAF(handle)
        end_s = init_s + n_intervals * 2 * radius_s
        daf.add_array(b"test body", (init_s, end_s, target, center, 1, data_type), np.concatenate([*records, trailer]))
