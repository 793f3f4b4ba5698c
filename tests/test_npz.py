"""npz.py: the in-memory .npz archive is what np.savez stores, member by member."""

import io
import zipfile

import numpy as np
import pytest

from ilc_pin.store.npz import npz_bytes


def savez_bytes(arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def members(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        assert z.testzip() is None  # every member's CRC is right
        return {name: z.read(name) for name in z.namelist()}


rng = np.random.default_rng(3)
CASES = {
    "trial-like": {"t": np.linspace(0, 1, 101), "q": rng.random((101, 2)),
                   "J": np.float64(0.25), "diverged": np.bool_(False),
                   "phase": np.str_("main"), "index": np.int64(7)},
    "layouts": {"fortran": np.asfortranarray(rng.random((4, 3))),
                "strided": rng.random((6, 5))[::2, 1::2], "empty": np.zeros((0, 3)),
                "big_endian": np.arange(5, dtype=">f8"), "complex": rng.random(3) + 1j,
                "bytes": np.arange(10, dtype=np.uint8), "three_d": rng.random((2, 3, 4))},
    "plain values": {"a_float": 1.5, "a_list": [[1, 2], [3, 4]], "a_str": "hello",
                     "non_ascii_é": np.ones(2)},
    "nothing": {},
}


@pytest.mark.parametrize("name", CASES)
def test_each_member_is_the_npy_file_np_savez_stores(name):
    arrays = CASES[name]
    assert members(npz_bytes(arrays)) == members(savez_bytes(arrays))


@pytest.mark.parametrize("name", CASES)
def test_np_load_reads_back_the_same_arrays(name):
    arrays = CASES[name]
    with np.load(io.BytesIO(npz_bytes(arrays)), allow_pickle=False) as z:
        assert z.files == list(arrays)
        for key, value in arrays.items():
            want = np.asarray(value)
            assert z[key].dtype == want.dtype and z[key].shape == want.shape
            np.testing.assert_array_equal(z[key], want)


def test_object_arrays_and_headers_too_long_for_format_1_0_go_through_np_savez():
    objects = {"o": np.array([{"a": 1}, None], dtype=object)}
    with np.load(io.BytesIO(npz_bytes(objects)), allow_pickle=True) as z:
        assert z["o"][0] == {"a": 1} and z["o"][1] is None
    wide = {"w": np.zeros(2, dtype=[(f"field_{i}", "f8") for i in range(4000)])}
    with pytest.warns(UserWarning, match="format 2.0"):  # np.save's warning
        data = npz_bytes(wide)
    with np.load(io.BytesIO(data), max_header_size=10**6) as z:
        assert z["w"].dtype == wide["w"].dtype
