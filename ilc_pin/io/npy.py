"""Reading a user's .npy file as a plain numeric array, never as pickled objects.

`np.load` on an arbitrary file raises many kinds of errors (and for pickled data advises
`allow_pickle`, which would run code from the file). `read_numeric_npy` reads only the
.npy format's header first, checks dtype and shape, then the data; any problem is a
`ConfigError` naming the field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ilc_pin.errors import ConfigError

HOW = "save it with numpy.save(path, array) from a float array of that shape"


def read_numeric_npy(path: Path, shape: tuple[int, ...], field: str) -> np.ndarray:
    """The float array stored in the .npy file at `path`, which must have `shape` and
    finite values; `ConfigError` naming `field` otherwise."""
    want = f"a .npy file holding a finite numeric array of shape {shape}"
    try:
        if not path.is_file():
            raise ConfigError(f"'{field}': file not found: {path}")
        with path.open("rb") as f:
            version = np.lib.format.read_magic(f)
            header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                      else np.lib.format.read_array_header_2_0)(f)
            got_shape, _, dtype = header
            if dtype.hasobject or dtype.kind not in "iuf" or dtype.fields:
                raise ConfigError(f"'{field}': {path} holds {dtype} values, not plain "
                                  f"numbers; expected {want}: {HOW}")
            if tuple(got_shape) != shape:
                raise ConfigError(f"'{field}': {path} holds an array of shape "
                                  f"{tuple(got_shape)}; expected {want}: {HOW}")
        u = np.load(path, allow_pickle=False)
    except ConfigError:
        raise
    except OSError as exc:
        raise ConfigError(f"'{field}': {str(path)[:120]} cannot be read: "
                          f"{exc.strerror or exc}; expected {want}") from None
    except (ValueError, EOFError) as exc:  # not .npy at all (npz, text, binary)
        raise ConfigError(f"'{field}': {path} is not a NumPy .npy file ({exc.__class__.__name__}"
                          f"); expected {want}: {HOW}") from None
    u = np.asarray(u, dtype=float)
    bad = int(np.size(u) - np.isfinite(u).sum())
    if bad:
        raise ConfigError(f"'{field}': {path} has {bad} non-finite values (NaN or inf); "
                          f"expected {want}")
    return u
