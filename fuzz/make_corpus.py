#!/usr/bin/env python3
"""Seed corpora for the fuzz targets, generated into the build tree (issue #10).

usage: make_corpus.py SHARED_DIR OUT_DIR

Writes OUT_DIR/<target>/ seeds from:
  - the real clouds in SHARED_DIR/data/clouds (PCD ascii + binary_compressed as shipped), and
    small PCD (ascii / binary / binary_compressed) and PLY (ascii / binary LE / BE, with normals,
    with a face list) files re-encoded here from their first points;
  - depth images (16-bit PNG, .npy float32 / float64 / uint16, v1 and v2 headers) built from a
    synthetic table-and-box depth map;
  - the golden byte vectors of SHARED_DIR/reference/robot-protocols.md §14 (hex parsed from the
    table, each routed to the target whose peer sends it).
fuzz_seed_tool adds the seeds that the product's own encoders write. Nothing of SHARED_DIR is
committed: scripts/fuzz regenerates this every run.
"""
import os
import re
import struct
import sys
import zlib

import numpy as np


def put(out, target, name, data):
    d = os.path.join(out, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def read_ascii_pcd_points(path, n):
    pts = []
    with open(path, "rb") as f:
        lines = f.read().split(b"\n")
    body = False
    for line in lines:
        if body:
            v = line.split()
            if len(v) >= 3:
                pts.append([float(v[0]), float(v[1]), float(v[2])])
                if len(pts) >= n:
                    break
        elif line.startswith(b"DATA"):
            body = True
    return np.array(pts, dtype=np.float32)


def lzf_literals(raw):
    # LZF stream made of literal runs only (control byte c < 32: c + 1 literal bytes follow);
    # valid input for PCL's lzfDecompress.
    out = bytearray()
    for i in range(0, len(raw), 32):
        chunk = raw[i:i + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


def pcd(points, normals, encoding, viewpoint="0 0 0 1 0 0 0"):
    n = len(points)
    fields = ["x", "y", "z"] + (["normal_x", "normal_y", "normal_z"] if normals is not None else [])
    cols = [points[:, 0], points[:, 1], points[:, 2]]
    if normals is not None:
        cols += [normals[:, 0], normals[:, 1], normals[:, 2]]
    k = len(fields)
    head = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS %s\nSIZE %s\nTYPE %s\nCOUNT %s\n"
            "WIDTH %d\nHEIGHT 1\nVIEWPOINT %s\nPOINTS %d\nDATA %s\n" %
            (" ".join(fields), " ".join(["4"] * k), " ".join(["F"] * k), " ".join(["1"] * k), n, viewpoint, n,
             encoding)).encode()
    if encoding == "ascii":
        body = "".join(" ".join("%.6f" % c[i] for c in cols) + "\n" for i in range(n)).encode()
    elif encoding == "binary":
        body = np.stack(cols, axis=1).astype("<f4").tobytes()
    else:  # binary_compressed: fields stored one after another (SoA), then LZF
        raw = b"".join(c.astype("<f4").tobytes() for c in cols)
        comp = lzf_literals(raw)
        body = struct.pack("<II", len(comp), len(raw)) + comp
    return head + body


def ply(points, normals, fmt, faces=False):
    n = len(points)
    props = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals is not None else [])
    head = "ply\nformat %s 1.0\ncomment viewpoint 0 0 0\nelement vertex %d\n" % (fmt, n)
    head += "".join("property float %s\n" % p for p in props)
    if faces:
        head += "element face 1\nproperty list uchar int vertex_indices\n"
    head += "end_header\n"
    data = points if normals is None else np.concatenate([points, normals], axis=1)
    if fmt == "ascii":
        body = "".join(" ".join("%.6f" % v for v in row) + "\n" for row in data)
        if faces:
            body += "3 0 1 2\n"
        return head.encode() + body.encode()
    e = "<" if fmt == "binary_little_endian" else ">"
    body = data.astype(e + "f4").tobytes()
    if faces:
        body += struct.pack(e + "B3i", 3, 0, 1, 2)
    return head.encode() + body


def png16(depth_mm):
    h, w = depth_mm.shape

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    rows = b"".join(b"\x00" + depth_mm[v].astype(">u2").tobytes() for v in range(h))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def png8(img):
    h, w = img.shape

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    rows = b"".join(b"\x00" + img[v].astype("u1").tobytes() for v in range(h))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def npy(arr, version=1):
    descr = {np.dtype("<f4"): "<f4", np.dtype("<f8"): "<f8", np.dtype("<u2"): "<u2"}[arr.dtype]
    header = "{'descr': '%s', 'fortran_order': False, 'shape': (%d, %d), }" % (descr, arr.shape[0], arr.shape[1])
    pre = 10 if version == 1 else 12
    header += " " * ((64 - (pre + len(header) + 1) % 64) % 64) + "\n"
    if version == 1:
        magic = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header))
    else:
        magic = b"\x93NUMPY\x02\x00" + struct.pack("<I", len(header))
    return magic + header.encode() + arr.tobytes()


def depth_scene(w, h):
    # A table at 0.9 m with a box on it, a few dropouts (0), like the simulator's renders.
    d = np.full((h, w), 0.9, dtype=np.float32)
    d[h // 3:2 * h // 3, w // 3:2 * w // 3] = 0.8
    d[0, 0] = 0.0
    d[h - 1, w // 2] = 0.0
    return d


def golden(md_path):
    """(label, bytes) for each hex vector in the §14 table of robot-protocols.md."""
    out = []
    try:
        text = open(md_path, encoding="utf-8").read()
    except OSError:
        return out
    m = re.search(r"## 14\..*?\n(.*?)\n## 15", text, re.S)
    if not m:
        return out
    for row in m.group(1).splitlines():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        if len(cells) != 2 or not cells[1].startswith(("`", "60 bytes", "server", "starts")):
            continue
        label, value = cells
        # Every `hex` group and `ASCII text` group in order; '/' separates request / reply.
        for k, part in enumerate(value.split(" / ")):
            data = b""
            for tok in re.findall(r"ASCII `([^`]*)`|`([^`]*)`", part):
                ascii_text, code = tok
                if ascii_text:
                    data += ascii_text.encode()
                elif re.fullmatch(r"[0-9A-Fa-f ]+", code):
                    data += bytes.fromhex(code)
                else:
                    data += code.replace("\\n", "\n").encode()
            if data:
                out.append(("%s#%d" % (label, k), data))
    return out


def route(label):
    if label.startswith("RTDE"):
        return "rtde"
    if label.startswith("Primary"):
        return "primary"
    if label.startswith("3F"):
        return "modbus"
    if label.startswith("Dashboard"):
        return "dashboard"
    return None


def main():
    shared, out = sys.argv[1], sys.argv[2]
    clouds = os.path.join(shared, "data", "clouds")
    count = 0
    # Real files as shipped (the fuzzers truncate them to -max_len).
    for name in sorted(os.listdir(clouds)) if os.path.isdir(clouds) else []:
        if name.endswith(".pcd") and os.path.getsize(os.path.join(clouds, name)) < 200_000:
            put(out, "pcd", name, open(os.path.join(clouds, name), "rb").read())
            count += 1
    krylon = os.path.join(clouds, "krylon.pcd")
    pts = read_ascii_pcd_points(krylon, 40) if os.path.exists(krylon) else np.zeros((0, 3), np.float32)
    if len(pts) == 0:
        pts = np.array([[0.1 * i, -0.2, 0.5 + 0.01 * i] for i in range(20)], dtype=np.float32)
    nrm = np.tile(np.array([[0, 0, -1]], dtype=np.float32), (len(pts), 1))
    for enc in ("ascii", "binary", "binary_compressed"):
        put(out, "pcd", "small_%s.pcd" % enc, pcd(pts, None, enc))
        put(out, "pcd", "small_%s_normals.pcd" % enc, pcd(pts, nrm, enc, "0.1 0 0.5 1 0 0 0"))
        count += 2
    for fmt in ("ascii", "binary_little_endian", "binary_big_endian"):
        put(out, "ply", "small_%s.ply" % fmt, ply(pts, None, fmt))
        put(out, "ply", "small_%s_normals_faces.ply" % fmt, ply(pts, nrm, fmt, faces=True))
        count += 2
    for (w, h) in ((8, 6), (32, 24)):
        d = depth_scene(w, h)
        put(out, "depth_png", "scene_%dx%d.png" % (w, h), png16(np.round(d * 1000).astype(np.uint16)))
        put(out, "depth_npy", "scene_%dx%d_f4.npy" % (w, h), npy(d.astype("<f4")))
        put(out, "depth_npy", "scene_%dx%d_f8_v2.npy" % (w, h), npy(d.astype("<f8"), version=2))
        put(out, "depth_npy", "scene_%dx%d_u2.npy" % (w, h), npy(np.round(d * 1000).astype("<u2")))
        count += 4
    put(out, "depth_png", "gray8.png", png8(np.full((4, 4), 200)))  # wrong depth: an error path
    count += 1
    for label, data in golden(os.path.join(shared, "reference", "robot-protocols.md")):
        target = route(label)
        if target:
            safe = re.sub(r"[^A-Za-z0-9]+", "_", label).strip("_")[:60]
            put(out, target, "golden_%s.bin" % safe, data)
            count += 1
    print("make_corpus: %d seeds from %s into %s" % (count, shared, out))


if __name__ == "__main__":
    main()
