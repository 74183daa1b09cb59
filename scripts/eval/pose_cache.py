"""Reading npr's .poseset(.gz) pose caches (crates/npr-data/src/cache.rs: an 80-byte header with
#V, #F, the pose count and the name block's length at offsets 16, 24, 32 and 40, then the names,
the faces as u32, the template and the poses as f64), for the scripts beside this one."""

import gzip
import pathlib
import struct

import numpy as np


def read_cache(path, hint=""):
    """Template `#V by 3` and poses `N by #V by 3` of the cache at `path`; exits naming the
    file (and `hint`, what to pass instead) when it is not a pose cache."""
    path = pathlib.Path(path)
    data = path.read_bytes()
    if path.suffix == ".gz":
        data = gzip.decompress(data)
    if data[:8] != b"NPRPOSE\0":
        raise SystemExit(f"{path}: not an npr pose cache (no NPRPOSE magic){hint}")
    nv, nf, n, name_bytes = struct.unpack_from("<QQQQ", data, 16)
    offset = 80 + name_bytes + 12 * nf
    template = np.frombuffer(data, "<f8", 3 * nv, offset).reshape(nv, 3)
    offset += 24 * nv
    poses = np.frombuffer(data, "<f8", 3 * nv * n, offset).reshape(n, nv, 3)
    return template, poses
