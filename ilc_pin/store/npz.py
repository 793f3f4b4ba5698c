"""An .npz archive built in memory, in one piece: what `np.savez` writes, faster.

`np.savez` streams each array through `zipfile` into the open file: a dozen seeks and
small writes per array, about 0.6 ms for a trial of a dozen small arrays. `npz_bytes`
builds the same archive as bytes: each member is the .npy file `np.save` would write
(numpy's own header), stored uncompressed in a plain ZIP archive, so `np.load` reads it
like any .npz. The header of each (dtype, shape) is built once; a run writes the same
shapes every trial.

Arrays that would need ZIP64 (4 GiB and more), object arrays (pickled) or a .npy
header of format 2.0 go through `np.savez` instead.
"""

from __future__ import annotations

import io
import struct
import zlib
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.lib import format as npy_format

#: ZIP fields as np.savez writes them: stored, dated 1980-01-01 00:00, mode 0600.
_DOS_TIME, _DOS_DATE = 0, (1 << 5) | 1
_VERSION, _MADE_BY = 20, (3 << 8) | 20
_MODE = 0o600 << 16
_LOCAL = struct.Struct("<IHHHHHIIIHH")
_CENTRAL = struct.Struct("<IHHHHHHIIIHHHHHII")
_END = struct.Struct("<IHHHHIIH")
#: Below the ZIP32 limits (sizes and offsets), with room for headers.
_LIMIT = 0xFFFFFFFF - (1 << 20)


@lru_cache(maxsize=256)
def npy_header(dtype: np.dtype, shape: tuple[int, ...], fortran_order: bool) -> bytes:
    """The .npy (format 1.0) header numpy writes; ValueError if it needs format 2.0."""
    buf = io.BytesIO()
    npy_format.write_array_header_1_0(
        buf, {"descr": npy_format.dtype_to_descr(dtype), "fortran_order": fortran_order,
              "shape": shape})
    return buf.getvalue()


def npz_bytes(arrays: dict[str, Any]) -> bytes:
    """The .npz archive of `arrays` (name -> array or scalar), as `np.savez(f, **arrays)`
    would store it; member `name.npy` holds arrays[name]."""
    members = []
    for name, value in arrays.items():
        a = np.asarray(value)
        if a.dtype.hasobject or a.nbytes > _LIMIT:
            return _savez(arrays)
        # like np.save: Fortran order only for arrays that are Fortran- but not C-ordered
        fortran = a.flags.f_contiguous and not a.flags.c_contiguous
        try:
            header = npy_header(a.dtype, a.shape, fortran)
        except ValueError:  # a header too long for format 1.0
            return _savez(arrays)
        data = a.tobytes("F" if fortran else "C")
        members.append(((name + ".npy").encode(), header, data))
    local: list[bytes] = []
    central: list[bytes] = []
    offset = 0
    for name, header, data in members:
        crc = zlib.crc32(data, zlib.crc32(header))
        size = len(header) + len(data)
        flags = 0 if name.isascii() else 0x800  # bit 11: the name is UTF-8
        head = _LOCAL.pack(0x04034B50, _VERSION, flags, 0, _DOS_TIME, _DOS_DATE, crc,
                           size, size, len(name), 0) + name
        central.append(_CENTRAL.pack(0x02014B50, _MADE_BY, _VERSION, flags, 0, _DOS_TIME,
                                     _DOS_DATE, crc, size, size, len(name), 0, 0, 0, 0,
                                     _MODE, offset) + name)
        local += (head, header, data)
        offset += len(head) + size
    directory = b"".join(central)
    if offset + len(directory) > _LIMIT or len(members) > 0xFFFF:
        return _savez(arrays)
    end = _END.pack(0x06054B50, 0, 0, len(members), len(members), len(directory), offset, 0)
    return b"".join(local) + directory + end


def _savez(arrays: dict[str, Any]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()
