"""Reader of the datasets written by `tongs datagen` (sim/dataset.h; format in docs/training.md).

Images, labels and metadata of every complete shard are memory-mapped (numpy.memmap), so a
dataset larger than memory trains without loading it. `Dataset.images(i)` gathers rows.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np

IMAGE_SHAPE = (15, 60, 60)
IMAGE_BYTES = 15 * 60 * 60

# ExampleMeta (sim/dataset.h): 96 bytes, little-endian, no padding.
META_DTYPE = np.dtype([
    ("scene_id", "<u4"),
    ("object_id", "<i4"),
    ("mode", "u1"),
    ("label", "u1"),
    ("flags", "u1"),
    ("scene_kind", "u1"),
    ("sample", "<f4", (3,)),
    ("rotation", "<f4", (9,)),  # column-major: approach, binormal, axis
    ("bottom_m", "<f4"),
    ("top_m", "<f4"),
    ("center_m", "<f4"),
    ("width_m", "<f4"),
    ("closing_points", "<u4"),
    ("reserved", "<u4"),
    ("depth_m", "<f4"),
    ("candidate_index", "<u4"),
    ("score", "<f4"),
])
assert META_DTYPE.itemsize == 96

FLAG_HALF_ANTIPODAL = 1 << 0
FLAG_FULL_ANTIPODAL = 1 << 1
FLAG_COLLIDES = 1 << 2
FLAG_TWIN = 1 << 3
FLAG_PROJECTED = 1 << 4

MODE_NAMES = {0: "gpd", 1: "improved"}


def shard_path(root: str, shard: int, suffix: str) -> str:
    return os.path.join(root, "shard_%05d.%s" % (shard, suffix))


@dataclass
class Shard:
    index: int
    images: np.ndarray  # (n, 15, 60, 60) uint8 memmap
    labels: np.ndarray  # (n,) uint8
    meta: np.ndarray    # (n,) META_DTYPE


class Dataset:
    """All complete shards of a dataset directory, concatenated in shard order."""

    def __init__(self, root: str):
        self.root = root
        man_path = os.path.join(root, "manifest.json")
        if os.path.exists(man_path):
            with open(man_path) as f:
                self.manifest = json.load(f)
        elif any(n.startswith("shard_") and n.endswith(".json") for n in os.listdir(root)):
            # Generation still running: no manifest yet, the shard markers tell what is complete.
            self.manifest = {"format": "tongs-grasp-dataset", "version": 1, "shards": [], "complete": False}
        else:
            raise FileNotFoundError("no manifest.json or shard in %r (run `tongs datagen` first)" % root)
        if self.manifest.get("format") != "tongs-grasp-dataset":
            raise ValueError("%r is not a tongs grasp dataset" % man_path)
        if self.manifest.get("version") != 1:
            raise ValueError("unsupported dataset version %r" % self.manifest.get("version"))
        self.shards: list[Shard] = []
        entries = list(self.manifest["shards"])
        # Shards completed after the manifest was written (another process still running) have
        # their marker: include them, so a dataset can be used while it grows.
        listed = {int(e["shard"]) for e in entries}
        for name in sorted(os.listdir(root)):
            if name.startswith("shard_") and name.endswith(".json"):
                k = int(name[6:11])
                if k not in listed:
                    with open(os.path.join(root, name)) as f:
                        marker = json.load(f)
                    entries.append({"shard": k, "count": int(marker["count"])})
        entries.sort(key=lambda e: int(e["shard"]))
        for entry in entries:
            k = int(entry["shard"])
            n = int(entry["count"])
            if n == 0:
                continue
            img_path = shard_path(root, k, "images")
            size = os.path.getsize(img_path)
            if size != n * IMAGE_BYTES:
                raise ValueError("%s: %d bytes, manifest says %d examples" % (img_path, size, n))
            images = np.memmap(img_path, dtype=np.uint8, mode="r", shape=(n,) + IMAGE_SHAPE)
            labels = np.fromfile(shard_path(root, k, "labels"), dtype=np.uint8)
            meta = np.fromfile(shard_path(root, k, "meta"), dtype=META_DTYPE)
            if labels.shape[0] != n or meta.shape[0] != n:
                raise ValueError("shard %d: labels/meta sizes disagree with the manifest" % k)
            if not np.array_equal(labels, meta["label"]):
                raise ValueError("shard %d: labels and meta disagree" % k)
            self.shards.append(Shard(k, images, labels, meta))
        self.offsets = np.cumsum([0] + [s.labels.shape[0] for s in self.shards])
        self.labels = np.concatenate([s.labels for s in self.shards]) if self.shards else np.zeros(0, np.uint8)
        self.meta = np.concatenate([s.meta for s in self.shards]) if self.shards else np.zeros(0, META_DTYPE)

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def images(self, idx) -> np.ndarray:
        """Gathers images idx (any int array) into a new (len(idx), 15, 60, 60) uint8 array."""
        idx = np.asarray(idx, dtype=np.int64)
        out = np.empty((idx.shape[0],) + IMAGE_SHAPE, dtype=np.uint8)
        shard_of = np.searchsorted(self.offsets, idx, side="right") - 1
        for s in np.unique(shard_of):
            sel = np.nonzero(shard_of == s)[0]
            local = idx[sel] - self.offsets[s]
            order = np.argsort(local)  # sequential reads within the memmap
            out[sel[order]] = self.shards[s].images[local[order]]
        return out


def split_by_object(meta: np.ndarray, val_fraction: float, seed: int):
    """Validation split with no object in both sets (docs/training.md "Validation split").

    Objects (object_id >= 0) are drawn into the validation set with probability val_fraction by a
    seeded hash. Validation = examples grasping a validation object, plus examples without an
    object (-1) in scenes where a validation object was grasped; training = every example of the
    other scenes. So no training image comes from a scene that shows a validation object: with
    per-instance procedural ids this is a split by scene, with a mesh set a split by mesh.
    """
    objects = np.unique(meta["object_id"][meta["object_id"] >= 0])
    rng = np.random.default_rng(seed)
    perm = rng.permutation(objects.shape[0])
    n_val = max(1, int(round(val_fraction * objects.shape[0]))) if objects.shape[0] > 1 else 0
    val_objects = objects[perm[:n_val]]
    is_val_obj = np.isin(meta["object_id"], val_objects)
    val_scenes = np.unique(meta["scene_id"][is_val_obj])
    in_val_scene = np.isin(meta["scene_id"], val_scenes)
    val = np.nonzero(is_val_obj | (in_val_scene & (meta["object_id"] < 0)))[0]
    train = np.nonzero(~in_val_scene)[0]
    return train, val, val_objects
