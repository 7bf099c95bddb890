"""Trainer <-> C++ checks (docs/training.md): the exported weight file loads in tongs and tongs'
SIMD network reproduces the trainer's scores to 1e-4; the Python reader reads what `tongs datagen`
writes; a tiny smoke training runs end to end (seconds).

Needs the `tongs` binary: $TONGS_BIN (set by ctest), else build/*/tools/tongs.
"""
from __future__ import annotations

import glob
import json
import os
import struct
import subprocess
import sys

import numpy as np
import pytest
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "python"))

from tongs_train import export  # noqa: E402
from tongs_train.dataset import META_DTYPE, Dataset, split_by_object  # noqa: E402
from tongs_train.model import LeNet15  # noqa: E402

torch.set_num_threads(2)


def tongs_bin():
    b = os.environ.get("TONGS_BIN")
    if b and os.path.exists(b):
        return b
    found = sorted(glob.glob(os.path.join(ROOT, "build", "*", "tools", "tongs")), key=os.path.getmtime)
    if not found:
        pytest.skip("tongs binary not built (set TONGS_BIN)")
    return found[-1]


def sparse_images(n, seed):
    """Images like the encoder's: mostly empty, a blob of occupied pixels per channel."""
    rng = np.random.default_rng(seed)
    img = np.zeros((n, 15, 60, 60), np.uint8)
    for i in range(n):
        r0, c0 = rng.integers(5, 35, 2)
        h, w = rng.integers(5, 25, 2)
        img[i, :, r0:r0 + h, c0:c0 + w] = rng.integers(0, 256, (15, h, w))
    return img


def random_model(seed):
    torch.manual_seed(seed)
    m = LeNet15(dropout=0.5, mean=np.linspace(3, 20, 15))
    m.eval()
    return m


def test_export_layout_and_round_trip(tmp_path):
    m = random_model(1)
    t = export.tensors_from_model(m)
    data = export.serialize(t)
    assert data[:8] == b"TONGSNN\0"
    assert struct.unpack_from("<II", data, 8) == (1, 8)
    n_floats = 7500 + 20 + 25000 + 50 + 3_600_000 + 500 + 1000 + 2
    assert len(data) == 16 + 8 * 36 + 4 * n_floats + 8
    back = export.parse(data)
    for k in t:
        np.testing.assert_array_equal(back[k], t[k])
    # ip1 is stored feature-major: weight(unit u, feature k) at k*500 + u.
    np.testing.assert_array_equal(back["ip1.weight"][123, 45], m.ip1.weight.detach().numpy()[45, 123])
    # A flipped byte breaks the checksum.
    bad = bytearray(data)
    bad[1000] ^= 1
    with pytest.raises(ValueError):
        export.parse(bytes(bad))


def test_folded_normalisation_matches_model():
    m = random_model(2)
    x = sparse_images(8, 3)
    with torch.no_grad():
        y = m(torch.from_numpy(x.astype(np.float32))).double()
    s_model = (y[:, 1] - y[:, 0]).numpy()
    s_export = export.forward_tensors(export.tensors_from_model(m), x)
    np.testing.assert_allclose(s_export, s_model, rtol=0, atol=1e-4 * max(1.0, np.abs(s_model).max()))


def test_cpp_network_reproduces_trainer_scores(tmp_path):
    tongs = tongs_bin()
    m = random_model(4)
    # Scale the output layer so the scores span a useful range (|s| ~ 1..10).
    with torch.no_grad():
        m.ip2.weight.mul_(20.0)
    x = sparse_images(32, 5)
    with torch.no_grad():
        y = m(torch.from_numpy(x.astype(np.float32)))
    s_torch = (y[:, 1] - y[:, 0]).double().numpy()
    model_path = tmp_path / "m.tnn"
    export.save(m, str(model_path))
    (tmp_path / "x.u8").write_bytes(x.tobytes())
    out = subprocess.run([tongs, "train", "--check-export", str(model_path), "--images", str(tmp_path / "x.u8"),
                          "--scores-out", str(tmp_path / "s.f32"), "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["images"] == 32
    s_cpp = np.fromfile(tmp_path / "s.f32", dtype="<f4").astype(np.float64)
    tol = 1e-4 * np.maximum(1.0, np.abs(s_torch))
    assert np.all(np.abs(s_cpp - s_torch) <= tol), np.max(np.abs(s_cpp - s_torch))
    assert np.abs(s_torch).max() > 0.5  # the comparison is not between near-zero scores


def write_synthetic_dataset(root, n_scenes=40, per_scene=8, seed=0):
    """A learnable dataset in the on-disk format (positives carry a bright patch in channel 3)."""
    os.makedirs(root, exist_ok=True)
    rng = np.random.default_rng(seed)
    n = n_scenes * per_scene
    img = sparse_images(n, seed)
    meta = np.zeros(n, META_DTYPE)
    meta["scene_id"] = np.repeat(np.arange(n_scenes), per_scene)
    meta["object_id"] = meta["scene_id"] * 16
    meta["mode"] = rng.integers(0, 2, n)
    labels = (rng.random(n) < 0.4).astype(np.uint8)
    img[labels == 1, 3, 25:35, 25:35] = 250
    meta["label"] = labels
    img.tofile(os.path.join(root, "shard_00000.images"))
    labels.tofile(os.path.join(root, "shard_00000.labels"))
    meta.tofile(os.path.join(root, "shard_00000.meta"))
    man = {"format": "tongs-grasp-dataset", "version": 1, "count": n, "positives": int(labels.sum()),
           "shards": [{"shard": 0, "count": n, "positives": int(labels.sum())}]}
    with open(os.path.join(root, "manifest.json"), "w") as f:
        json.dump(man, f)
    with open(os.path.join(root, "shard_00000.json"), "w") as f:
        json.dump({"shard": 0, "count": n}, f)


def test_split_by_object_is_disjoint(tmp_path):
    write_synthetic_dataset(str(tmp_path / "d"))
    ds = Dataset(str(tmp_path / "d"))
    tr, va, vobj = split_by_object(ds.meta, 0.25, 7)
    assert len(tr) and len(va) and len(vobj) == 10
    assert not set(ds.meta["object_id"][tr]) & set(ds.meta["object_id"][va])
    assert not set(ds.meta["scene_id"][tr]) & set(ds.meta["scene_id"][va])


def test_smoke_training_end_to_end(tmp_path):
    d = str(tmp_path / "d")
    write_synthetic_dataset(d)
    out = str(tmp_path / "m.tnn")
    r = subprocess.run([sys.executable, "-m", "tongs_train", "--data", d, "--out", out, "--epochs", "2",
                        "--epoch-size", "128", "--batch", "32", "--seed", "3"],
                       capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=os.path.join(ROOT, "python")))
    assert r.returncode == 0, r.stderr
    rep = json.load(open(str(tmp_path / "m.json")))
    assert rep["epochs_run"] >= 1 and rep["export_max_rel_error"] < 1e-4
    assert 0.0 <= rep["validation"]["accuracy"] <= 1.0
    png = open(str(tmp_path / "m.png"), "rb").read()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    export.parse(open(out, "rb").read())


def test_reads_datagen_output_and_resumes(tmp_path):
    tongs = tongs_bin()
    d = str(tmp_path / "gen")
    cmd = [tongs, "datagen", "--out", d, "--scenes", "2", "--scenes-per-shard", "1", "--samples", "40",
           "--max-per-scene", "6", "--threads", "2", "--seed", "11", "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    first = json.loads(r.stdout.strip().splitlines()[-1])
    assert first["shards_done"] == 2 and first["shards_skipped"] == 0
    ds = Dataset(d)
    assert len(ds) == first["dataset_examples"] > 0
    assert ds.manifest["complete"] and ds.manifest["seed"] == 11
    assert set(np.unique(ds.meta["mode"])) <= {0, 1}
    imgs = ds.images(np.arange(len(ds)))
    assert imgs.shape[1:] == (15, 60, 60) and imgs.max() > 0
    # Rotation columns are unit vectors.
    rot = ds.meta["rotation"].reshape(-1, 3, 3)
    np.testing.assert_allclose(np.linalg.norm(rot, axis=2), 1.0, atol=1e-4)
    # A rerun skips both shards and leaves the data unchanged.
    before = open(os.path.join(d, "shard_00000.images"), "rb").read()
    r2 = subprocess.run(cmd, capture_output=True, text=True)
    assert r2.returncode == 0, r2.stderr
    second = json.loads(r2.stdout.strip().splitlines()[-1])
    assert second["shards_skipped"] == 2
    assert open(os.path.join(d, "shard_00000.images"), "rb").read() == before
