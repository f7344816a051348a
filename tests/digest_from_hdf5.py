#!/usr/bin/python3
"""Recomputes a dragsim checkpoint's state digest from its HDF5 arrays, without dragsim.

Usage: HDF5_PLUGIN_PATH=build/hdf5_plugins /usr/bin/python3 tests/digest_from_hdf5.py CHECKPOINT...

Prints each file's digest as 16 hex digits (as summary.json writes it), one line a file. The digest is XXH64 (seed 0)
of the bytes below, fed in this order (README.md, "Checking a digest by hand"); every value
is little-endian:
   1. step                                 int64    (root attribute "step")
   2. body count n                         int64    (length of /bodies/x)
   3. x[0..n), then y[0..n)                binary64 (/bodies/x, /bodies/y)
   4. image_x[i], image_y[i], body by body int32    (/bodies/image_x, /bodies/image_y)
   5. vx, vy, omega, fx, fy, torque        binary64, each a whole array of n (/bodies/...)
   6. wall springs bottom, then top        binary64, each n (/walls/spring_bottom, spring_top)
   7. for each tangential spring whose xi is not all zero bits, by (first, second) ascending:
      first uint32, second uint32, xi binary64 (/springs/first, second, xi)
The checkpoint's datasets are compressed with zstd (HDF5 filter 32015): HDF5_PLUGIN_PATH
must name the folder holding dragsim's plugin (a build's hdf5_plugins, or an installed
lib/hdf5/plugin). Needs only Debian's python3-h5py (with numpy) and python3-xxhash; it
imports nothing from dragsim, on purpose.
"""
import sys


def fail(message):
    sys.exit("digest_from_hdf5.py: " + message)


try:
    import numpy as np
except Exception as e:  # noqa: BLE001 - any import failure is reported the same way
    fail("cannot import numpy (Debian: python3-numpy): %s" % e)
try:
    import h5py
except Exception as e:  # noqa: BLE001
    fail("cannot import h5py (Debian: python3-h5py): %s" % e)
try:
    import xxhash
except Exception as e:  # noqa: BLE001
    fail("cannot import xxhash (Debian: python3-xxhash): %s" % e)

BODY_FIELDS = ("vx", "vy", "omega", "fx", "fy", "torque")


def read(f, name, dtype, n=None):
    """A 1-D dataset as a contiguous little-endian array of dtype, its length checked."""
    try:
        data = f[name][()]
    except KeyError:
        fail("%s has no dataset /%s" % (f.filename, name))
    except OSError as e:
        fail("cannot read /%s of %s (zstd, filter 32015: is HDF5_PLUGIN_PATH the folder with "
             "dragsim's libh5zstd.so?): %s" % (name, f.filename, e))
    data = np.asarray(data)
    if data.ndim != 1 or data.dtype.kind != np.dtype(dtype).kind or data.dtype.itemsize != np.dtype(dtype).itemsize:
        fail("/%s of %s is %s%s, not a 1-D %s array" % (name, f.filename, data.dtype, list(data.shape), dtype))
    if n is not None and data.shape[0] != n:
        fail("/%s of %s has %d elements, /bodies/x has %d" % (name, f.filename, data.shape[0], n))
    return np.ascontiguousarray(data, dtype=dtype)


def digest(path):
    with h5py.File(path, "r") as f:
        if "step" not in f.attrs:
            fail("%s has no root attribute step (not a dragsim checkpoint?)" % path)
        step = int(f.attrs["step"])
        x = read(f, "bodies/x", "<f8")
        n = x.shape[0]
        h = xxhash.xxh64(seed=0)
        h.update(np.array([step, n], dtype="<i8").tobytes())                      # 1, 2
        h.update(x)                                                               # 3
        h.update(read(f, "bodies/y", "<f8", n))
        images = np.empty((n, 2), dtype="<i4")                                    # 4
        images[:, 0] = read(f, "bodies/image_x", "<i4", n)
        images[:, 1] = read(f, "bodies/image_y", "<i4", n)
        h.update(images)
        for name in BODY_FIELDS:                                                  # 5
            h.update(read(f, "bodies/" + name, "<f8", n))
        h.update(read(f, "walls/spring_bottom", "<f8", n))                        # 6
        h.update(read(f, "walls/spring_top", "<f8", n))
        first = read(f, "springs/first", "<u4")                                   # 7
        m = first.shape[0]
        second = read(f, "springs/second", "<u4", m)
        xi = read(f, "springs/xi", "<f8", m)
    keep = xi.view("<u8") != 0  # a checkpoint stores only these; -0.0 is kept
    first, second, xi = first[keep], second[keep], xi[keep]
    order = np.lexsort((second, first))  # by first, then second
    first, second, xi = first[order], second[order], xi[order]
    if np.any(first >= second):
        fail("%s has a spring whose first body is not below its second" % path)
    if np.any((first[1:] == first[:-1]) & (second[1:] == second[:-1])):
        fail("%s has two springs on one pair" % path)
    springs = np.empty(first.shape[0], dtype=[("first", "<u4"), ("second", "<u4"), ("xi", "<f8")])
    assert springs.dtype.itemsize == 16  # packed: 4 + 4 + 8 bytes a spring, no padding
    springs["first"], springs["second"], springs["xi"] = first, second, xi
    h.update(springs.tobytes())
    return h.intdigest()


def main(argv):
    if len(argv) < 2 or any(a.startswith("-") for a in argv[1:]):
        sys.exit("usage: HDF5_PLUGIN_PATH=build/hdf5_plugins /usr/bin/python3 tests/digest_from_hdf5.py CHECKPOINT...")
    for path in argv[1:]:
        try:
            value = digest(path)
        except OSError as e:
            fail("cannot open %s: %s" % (path, e))
        print("%016x" % value)


if __name__ == "__main__":
    main(sys.argv)
