"""Writer (and reader) of the project weight format, byte-compatible with nn/weights.cc:

  magic "TONGSNN\\0" (8 bytes), u32 version = 1, u32 tensor count = 8,
  8 table entries: name (16 bytes, NUL-padded), u32 rank, u32 dims[4] (unused dims 0),
  the float32 data of the 8 tensors in table order,
  u64 FNV-1a 64 checksum of every preceding byte. All little-endian.

Tensors, in GPD's storage layouts (nn/lenet.h LeNetWeights):
  conv1.weight [20,15,5,5]  conv1.bias [20]  conv2.weight [50,20,5,5]  conv2.bias [50]
  ip1.weight [7200,500] (feature-major: weight(u, k) at k*500 + u, k in GPD's HWC order)
  ip1.bias [500]  ip2.weight [500,2] (weight(u, k) at k*2 + u)  ip2.bias [2]
"""
from __future__ import annotations

import struct

import numpy as np

MAGIC = b"TONGSNN\0"
VERSION = 1
TENSORS = [
    ("conv1.weight", (20, 15, 5, 5)),
    ("conv1.bias", (20,)),
    ("conv2.weight", (50, 20, 5, 5)),
    ("conv2.bias", (50,)),
    ("ip1.weight", (7200, 500)),
    ("ip1.bias", (500,)),
    ("ip2.weight", (500, 2)),
    ("ip2.bias", (2,)),
]


def fnv1a64(data: bytes) -> int:
    """FNV-1a 64 of data (sequential by definition: a plain loop, ~2 s for the 14 MB file)."""
    h = 1469598103934665603
    prime = 1099511628211
    mask = (1 << 64) - 1
    for b in data:
        h = ((h ^ b) * prime) & mask
    return h


def serialize(tensors: dict) -> bytes:
    """tensors: name -> numpy float32 array in the storage layout of TENSORS."""
    out = bytearray()
    out += MAGIC
    out += struct.pack("<II", VERSION, len(TENSORS))
    for name, shape in TENSORS:
        nb = name.encode()
        assert len(nb) < 16
        out += nb + b"\0" * (16 - len(nb))
        dims = list(shape) + [0] * (4 - len(shape))
        out += struct.pack("<5I", len(shape), *dims)
    for name, shape in TENSORS:
        a = np.ascontiguousarray(tensors[name], dtype="<f4")
        if a.shape != shape:
            raise ValueError("%s has shape %s, expected %s" % (name, a.shape, shape))
        if not np.all(np.isfinite(a)):
            raise ValueError("%s holds non-finite values" % name)
        out += a.tobytes()
    out += struct.pack("<Q", fnv1a64(bytes(out)))
    return bytes(out)


def parse(data: bytes) -> dict:
    """Inverse of serialize (checks magic, version, table, size and checksum)."""
    if data[:8] != MAGIC:
        raise ValueError("bad magic")
    version, count = struct.unpack_from("<II", data, 8)
    if version != VERSION or count != len(TENSORS):
        raise ValueError("version %d / %d tensors unsupported" % (version, count))
    pos = 16
    for name, shape in TENSORS:
        got = data[pos:pos + 16].rstrip(b"\0").decode()
        rank, *dims = struct.unpack_from("<5I", data, pos + 16)
        if got != name or tuple(dims[:rank]) != shape:
            raise ValueError("tensor table mismatch at %s" % name)
        pos += 36
    out = {}
    for name, shape in TENSORS:
        n = int(np.prod(shape))
        out[name] = np.frombuffer(data, dtype="<f4", count=n, offset=pos).reshape(shape).copy()
        pos += 4 * n
    if len(data) != pos + 8:
        raise ValueError("size mismatch")
    (stored,) = struct.unpack_from("<Q", data, pos)
    if stored != fnv1a64(data[:pos]):
        raise ValueError("checksum mismatch")
    return out


def tensors_from_model(model) -> dict:
    """GPD-layout tensors of a trained LeNet15, input normalisation folded into conv1."""
    from .model import fold_input_normalisation
    w1, b1 = fold_input_normalisation(model)
    return {
        "conv1.weight": w1.numpy(),
        "conv1.bias": b1.numpy(),
        "conv2.weight": model.conv2.weight.detach().float().numpy(),
        "conv2.bias": model.conv2.bias.detach().float().numpy(),
        # torch Linear weight is [out, in]; GPD stores it column-major = [in][out].
        "ip1.weight": model.ip1.weight.detach().float().numpy().T.copy(),
        "ip1.bias": model.ip1.bias.detach().float().numpy(),
        "ip2.weight": model.ip2.weight.detach().float().numpy().T.copy(),
        "ip2.bias": model.ip2.bias.detach().float().numpy(),
    }


def save(model, path: str) -> None:
    data = serialize(tensors_from_model(model))
    with open(path, "wb") as f:
        f.write(data)


def forward_tensors(tensors: dict, images_u8: np.ndarray) -> np.ndarray:
    """Scores (logit1 - logit0) of raw uint8 images under exported tensors, in float64
    torch arithmetic: the trainer-side reference the C++ network is compared with."""
    import torch
    x = torch.from_numpy(np.asarray(images_u8, dtype=np.float32)).double()
    t = {k: torch.from_numpy(v).double() for k, v in tensors.items()}
    x = torch.nn.functional.conv2d(x, t["conv1.weight"], t["conv1.bias"])
    x = torch.nn.functional.max_pool2d(x, 2)
    x = torch.nn.functional.conv2d(x, t["conv2.weight"], t["conv2.bias"])
    x = torch.nn.functional.max_pool2d(x, 2)
    f = x.permute(0, 2, 3, 1).reshape(x.shape[0], 7200)
    h = torch.relu(f @ t["ip1.weight"] + t["ip1.bias"])
    y = h @ t["ip2.weight"] + t["ip2.bias"]
    return (y[:, 1] - y[:, 0]).numpy()
