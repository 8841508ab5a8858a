#!/usr/bin/python3
"""Writes .npy and .npz files with real numpy (Debian's python3-numpy), for posevote's readers
(io/npy.h), and two manifests the C++ test (npy_test.cc) compares with what it reads.

    make_npy_files.py OUT_DIR

OUT_DIR/good.tsv, one line per array (an .npy file holds one, named "-"):
    file<TAB>array<TAB>dtype<TAB>shape<TAB>values
shape: dimensions joined by ',' ("" for a 0-d array); values: the elements in C order, joined by
' ', floats as float.hex() (exact), integers and bools as decimal.

OUT_DIR/bad.tsv, one line per damaged or unsupported file:
    file<TAB>code<TAB>text the error message must contain
code: posevote's status code name (util::StatusCodeName: parse_error, failed_precondition).
"""
import io
import os
import sys
import zipfile

import numpy as np


def values_text(a):
    flat = np.ascontiguousarray(a).reshape(-1)
    if a.dtype.kind == "f":
        return " ".join(float(v).hex() for v in flat)
    return " ".join(str(int(v)) for v in flat)


def main(out):
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(5)
    good = []

    def record(file, name, a):
        good.append("\t".join([file, name, a.dtype.name, ",".join(str(d) for d in a.shape), values_text(a)]))

    arrays = {
        "f4_2d": rng.normal(size=(5, 3)).astype(np.float32),
        "f8_3d": rng.normal(size=(2, 3, 4)),
        "i4_1d": rng.integers(-2**31, 2**31 - 1, size=7, dtype=np.int32),
        "i8_1d": np.array([-2**62, -1, 0, 1, 2**62 + 3], dtype=np.int64),
        "u1_2d": rng.integers(0, 256, size=(3, 2), dtype=np.uint8),
        "b1_1d": np.array([True, False, True, True]),
        "f4_scalar": np.array(0.1, dtype=np.float32),
        "i8_scalar": np.array(48, dtype=np.int64),
        "f4_empty": np.zeros((0, 3), np.float32),
        "f8_fortran_2d": np.asfortranarray(rng.normal(size=(4, 3))),
        "f4_fortran_3d": np.asfortranarray(rng.normal(size=(2, 3, 4)).astype(np.float32)),
        "i4_fortran_2d": np.asfortranarray(np.arange(12, dtype=np.int32).reshape(3, 4)),
    }
    for name, a in arrays.items():
        np.save(os.path.join(out, name + ".npy"), a)
        record(name + ".npy", "-", a)
    # Format versions 2.0 and 3.0 (4-byte header length).
    for version in [(2, 0), (3, 0)]:
        file = f"v{version[0]}.npy"
        with open(os.path.join(out, file), "wb") as f:
            np.lib.format.write_array(f, arrays["f8_3d"], version=version)
        record(file, "-", arrays["f8_3d"])

    # Archives: stored (savez) and deflated (savez_compressed), every array of above.
    for file, save in [("stored.npz", np.savez), ("deflated.npz", np.savez_compressed)]:
        save(os.path.join(out, file), **arrays)
        for name, a in arrays.items():
            record(file, name, a)
    np.savez(os.path.join(out, "empty.npz"))
    good.append("empty.npz\t\t\t\t")  # an archive without arrays: no line per array, but it must read

    bad = []

    def write_bad(file, data, code, text):
        with open(os.path.join(out, file), "wb") as f:
            f.write(data)
        bad.append("\t".join([file, code, text]))

    def npy_bytes(a, **kw):
        b = io.BytesIO()
        np.save(b, a, **kw)
        return b.getvalue()

    base = npy_bytes(arrays["f4_2d"])
    write_bad("truncated.npy", base[:-4], "parse_error", "(truncated?)")
    write_bad("surplus.npy", base + b"\0\0\0\0", "parse_error", "needs 60 bytes of data; the array has 64")
    write_bad("not_npy.npy", b"PK" + base[2:], "parse_error", "not an .npy array")
    write_bad("big_endian.npy", npy_bytes(arrays["f4_2d"].astype(">f4")), "failed_precondition",
              "big-endian element type '>f4'")
    write_bad("float16.npy", npy_bytes(arrays["f4_2d"].astype(np.float16)), "failed_precondition",
              "element type '<f2' is not read")
    write_bad("structured.npy", npy_bytes(np.zeros(3, dtype=[("a", "<f4"), ("b", "<i4")])), "failed_precondition",
              "structured dtype")
    write_bad("object.npy", npy_bytes(np.array([1, "a"], dtype=object), allow_pickle=True), "failed_precondition",
              "element type '|O' is not read")
    write_bad("bad_key.npy", base.replace(b"'shape'", b"'shapy'"), "parse_error", "header key 'shapy'")
    write_bad("no_brace.npy", base.replace(b"{", b" "), "parse_error", "expected '{'")
    more = base.replace(b"(5, 3)", b"(9, 3)")  # the header says 9 rows, the data holds 5
    write_bad("short_data.npy", more, "parse_error", "shape (9, 3) of float32 needs 108 bytes of data; the array has 60")
    overflow = npy_bytes(np.zeros((1, 1, 1), np.float32)).replace(b"(1, 1, 1)", b"(1099511627776, 1099511627776, 1099511627776)")
    # The header length field still says the old length: fix it (version 1.0: 2 bytes at 8).
    header_end = overflow.index(b"\n") + 1
    overflow = overflow[:8] + (header_end - 10).to_bytes(2, "little") + overflow[10:]
    write_bad("overflow.npy", overflow, "parse_error", "needs more than 2^64 bytes")
    long_header = bytearray(base)
    long_header[8:10] = (60000).to_bytes(2, "little")
    write_bad("header_length.npy", bytes(long_header), "parse_error", "the .npy header claims 60000 bytes")
    future = bytearray(base)
    future[6] = 9
    write_bad("version9.npy", bytes(future), "failed_precondition", ".npy format version 9.0")

    stored = open(os.path.join(out, "stored.npz"), "rb").read()
    write_bad("truncated.npz", stored[:-30], "parse_error", "damaged zip archive")
    write_bad("not_zip.npz", b"\x93NUMPY" + stored[6:], "parse_error", "not an .npz file")
    # A flipped byte inside the first member's data: its CRC-32 no longer matches.
    first = zipfile.ZipFile(io.BytesIO(stored)).infolist()[0]
    at = first.header_offset + 30 + len(first.filename.encode()) + len(first.extra) + 20
    damaged = bytearray(stored)
    damaged[at] ^= 1
    write_bad("crc.npz", bytes(damaged), "parse_error", "member 'f4_2d.npy': CRC-32 mismatch")
    # A member that is not a valid array: the message names the archive and the member.
    b = io.BytesIO()
    with zipfile.ZipFile(b, "w") as z:
        z.writestr("points.npy", base[:-4])
    write_bad("bad_member.npz", b.getvalue(), "parse_error", "bad_member.npz: member 'points.npy': shape (5, 3)")

    with open(os.path.join(out, "good.tsv"), "w") as f:
        f.write("\n".join(good) + "\n")
    with open(os.path.join(out, "bad.tsv"), "w") as f:
        f.write("\n".join(bad) + "\n")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: make_npy_files.py OUT_DIR")
    main(sys.argv[1])
