"""Training loop and CLI of tongs' grasp classifier (docs/training.md).

  /usr/bin/python3 -m tongs_train --data DIR [--data DIR2 ...] --out models/default.tnn

Balanced classes (each epoch draws the same number of positives and negatives), the hand's
symmetry twins from datagen as augmentation (training only), a validation split by object
(dataset.split_by_object), early stopping on the balanced validation loss, a learning-curve PNG,
export to the project weight format with the input normalisation folded into conv1, and a check
that the exported tensors reproduce the trained model's scores.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch

from . import export
from .dataset import FLAG_TWIN, MODE_NAMES, Dataset, split_by_object
from .model import LeNet15
from .png import plot_curves


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class Examples:
    """Several datasets seen as one index space."""

    def __init__(self, roots):
        self.sets = [Dataset(r) for r in roots]
        self.offsets = np.cumsum([0] + [len(s) for s in self.sets])
        metas = []
        for k, s in enumerate(self.sets):
            m = s.meta.copy()
            # Scenes and objects of different datasets are different (ids offset per dataset;
            # two mesh-set datasets over the same meshes should be generated as one dataset).
            m["scene_id"] = m["scene_id"].astype(np.int64) + (k << 28)
            obj = m["object_id"].astype(np.int64)
            m["object_id"] = np.where(obj >= 0, obj + (k << 24), -1)
            metas.append(m)
        self.meta = np.concatenate(metas)
        self.labels = self.meta["label"].astype(np.int64)

    def __len__(self):
        return int(self.offsets[-1])

    def images(self, idx) -> np.ndarray:
        idx = np.asarray(idx, dtype=np.int64)
        out = np.empty((idx.shape[0], 15, 60, 60), np.uint8)
        which = np.searchsorted(self.offsets, idx, side="right") - 1
        for k in np.unique(which):
            sel = np.nonzero(which == k)[0]
            out[sel] = self.sets[k].images(idx[sel] - self.offsets[k])
        return out


def balanced_epoch(labels: np.ndarray, idx: np.ndarray, size: int, rng) -> np.ndarray:
    """`size` indices from idx, half positives and half negatives (with replacement only when a
    class has fewer examples than its half), shuffled."""
    pos, neg = idx[labels[idx] == 1], idx[labels[idx] == 0]
    if pos.size == 0 or neg.size == 0:
        return rng.permutation(idx)[:size]
    half = size // 2
    p = rng.choice(pos, half, replace=pos.size < half)
    n = rng.choice(neg, size - half, replace=neg.size < size - half)
    return rng.permutation(np.concatenate([p, n]))


def scores_of(model, data: Examples, idx: np.ndarray, batch: int = 256) -> np.ndarray:
    model.eval()
    out = np.empty(idx.shape[0], np.float32)
    with torch.no_grad():
        for b in range(0, idx.shape[0], batch):
            x = torch.from_numpy(data.images(idx[b:b + batch]).astype(np.float32))
            y = model(x)
            out[b:b + batch] = (y[:, 1] - y[:, 0]).numpy()
    return out


def balanced_loss(scores: np.ndarray, labels: np.ndarray) -> float:
    """Cross-entropy of the 2-way softmax (logit difference = score), classes weighted equally."""
    z = np.where(labels == 1, -scores, scores).astype(np.float64)  # -log sigmoid(+-s)
    ce = np.logaddexp(0.0, z)
    parts = [ce[labels == c].mean() for c in (0, 1) if np.any(labels == c)]
    return float(np.mean(parts))


def metrics(scores: np.ndarray, labels: np.ndarray, meta: np.ndarray, ks=(1, 5, 10)) -> dict:
    pred = scores > 0
    pos = labels == 1
    m = {
        "examples": int(labels.shape[0]),
        "positives": int(pos.sum()),
        "accuracy": float(np.mean(pred == pos)) if labels.size else float("nan"),
        "balanced_accuracy": float(np.mean([np.mean(pred[pos]) if pos.any() else np.nan,
                                            np.mean(~pred[~pos]) if (~pos).any() else np.nan])),
        "precision": float(np.mean(pos[pred])) if pred.any() else float("nan"),
        "recall": float(np.mean(pred[pos])) if pos.any() else float("nan"),
        "loss_balanced": balanced_loss(scores, labels),
    }
    # Precision at top-k: per (scene, mode) group, the share of positives among the k best-scored
    # candidates (groups with at least k candidates), averaged over groups; `base` is the same
    # share for a random ranking (the group's positive rate), for comparison.
    groups = meta["scene_id"].astype(np.int64) * 4 + meta["mode"].astype(np.int64)
    order = np.lexsort((-scores, groups))
    g_sorted = groups[order]
    starts = np.r_[0, np.nonzero(np.diff(g_sorted))[0] + 1, g_sorted.shape[0]]
    for k in ks:
        prec, base = [], []
        for a, b in zip(starts[:-1], starts[1:]):
            if b - a >= k:
                prec.append(pos[order[a:a + k]].mean())
                base.append(pos[order[a:b]].mean())
        m["precision_at_%d" % k] = float(np.mean(prec)) if prec else float("nan")
        m["random_precision_at_%d" % k] = float(np.mean(base)) if base else float("nan")
        m["groups_at_%d" % k] = len(prec)
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="tongs_train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", action="append", required=True, help="dataset directory (repeatable)")
    ap.add_argument("--out", required=True, help="exported weight file (.tnn)")
    ap.add_argument("--report", help="JSON report (default: OUT with .json)")
    ap.add_argument("--curve", help="learning-curve PNG (default: OUT with .png)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    ap.add_argument("--epochs", type=int, default=30, help="maximum epochs")
    ap.add_argument("--epoch-size", type=int, default=0,
                    help="examples per balanced epoch (0: 2 x the larger class, at most 20000)")
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--weight-decay", type=float, default=1e-4)
    ap.add_argument("--dropout", type=float, default=0.5)
    ap.add_argument("--val-fraction", type=float, default=0.2)
    ap.add_argument("--patience", type=int, default=4, help="epochs without val improvement before stopping")
    ap.add_argument("--max-minutes", type=float, default=38.0,
                    help="wall-clock budget of the training loop (datagen of the default 400 scenes took 18 min on a loaded 2-core machine: together under 60)")
    ap.add_argument("--no-twins", action="store_true", help="do not train on the symmetry twins")
    ap.add_argument("--max-val", type=int, default=20000, help="cap on validation examples evaluated")
    args = ap.parse_args(argv)

    t_start = time.time()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    report_path = args.report or os.path.splitext(args.out)[0] + ".json"
    curve_path = args.curve or os.path.splitext(args.out)[0] + ".png"

    data = Examples(args.data)
    if len(data) == 0:
        log("tongs_train: the datasets hold no examples")
        return 2
    meta, labels = data.meta, data.labels
    twin = (meta["flags"] & FLAG_TWIN) != 0
    train_idx, val_idx, val_objects = split_by_object(meta, args.val_fraction, args.seed)
    if args.no_twins:
        train_idx = train_idx[~twin[train_idx]]
    val_idx = val_idx[~twin[val_idx]]  # validation on the candidates the planner would see
    if val_idx.shape[0] > args.max_val:
        val_idx = np.sort(rng.choice(val_idx, args.max_val, replace=False))
    n_pos = int(labels[train_idx].sum())
    n_neg = int(train_idx.shape[0] - n_pos)
    log("tongs_train: %d examples (%d positive); train %d (%d+ / %d-), val %d (%d objects held out)"
        % (len(data), int(labels.sum()), train_idx.shape[0], n_pos, n_neg, val_idx.shape[0], val_objects.shape[0]))
    if train_idx.shape[0] == 0 or val_idx.shape[0] == 0:
        log("tongs_train: empty training or validation split (need more objects)")
        return 2
    epoch_size = args.epoch_size or min(20000, 2 * max(n_pos, n_neg))
    epoch_size = max(args.batch, epoch_size)

    # Input normalisation from a training subsample (folded into conv1 at export).
    sub = np.sort(rng.choice(train_idx, min(2000, train_idx.shape[0]), replace=False))
    mean = data.images(sub).astype(np.float64).mean(axis=(0, 2, 3))
    model = LeNet15(dropout=args.dropout, scale=1.0 / 255.0, mean=mean)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=1)

    # A fixed balanced probe of the training set for the "train" curve (same size as val at most).
    probe = balanced_epoch(labels, train_idx, min(val_idx.shape[0], 4000), np.random.default_rng(args.seed + 1))
    history = {"epoch": [], "train_loss": [], "val_loss": [], "train_acc": [], "val_acc": [],
               "val_balanced_acc": [], "seconds": []}
    best = (math.inf, -1, None)
    deadline = t_start + 60.0 * args.max_minutes
    stopped = "max_epochs"
    for epoch in range(1, args.epochs + 1):
        model.train()
        order = balanced_epoch(labels, train_idx, epoch_size, rng)
        t0 = time.time()
        seen = 0
        for b in range(0, order.shape[0] - args.batch + 1, args.batch):
            idx = np.sort(order[b:b + args.batch])
            x = torch.from_numpy(data.images(idx).astype(np.float32))
            y = torch.from_numpy(labels[idx])
            opt.zero_grad()
            loss = torch.nn.functional.cross_entropy(model(x), y)
            loss.backward()
            opt.step()
            seen += idx.shape[0]
            if (b // args.batch) % 20 == 0:
                rate = seen / max(1e-9, time.time() - t0)
                eta = (order.shape[0] - seen) / max(rate, 1e-9)
                print("\r  epoch %d  %6d/%d  loss %.4f  %.0f img/s  ETA %3.0f s   "
                      % (epoch, seen, order.shape[0], float(loss), rate, eta), end="", file=sys.stderr, flush=True)
            if time.time() > deadline:
                break
        print("", file=sys.stderr)
        s_val = scores_of(model, data, val_idx)
        s_tr = scores_of(model, data, probe)
        mv = metrics(s_val, labels[val_idx], meta[val_idx])
        mt = metrics(s_tr, labels[probe], meta[probe])
        for k, v in (("epoch", epoch), ("train_loss", mt["loss_balanced"]), ("val_loss", mv["loss_balanced"]),
                     ("train_acc", mt["balanced_accuracy"]), ("val_acc", mv["accuracy"]),
                     ("val_balanced_acc", mv["balanced_accuracy"]), ("seconds", time.time() - t_start)):
            history[k].append(v)
        log("  epoch %d: train loss %.4f bal.acc %.4f | val loss %.4f acc %.4f bal.acc %.4f P@1 %.3f P@5 %.3f (%.0f s)"
            % (epoch, mt["loss_balanced"], mt["balanced_accuracy"], mv["loss_balanced"], mv["accuracy"],
               mv["balanced_accuracy"], mv["precision_at_1"], mv["precision_at_5"], time.time() - t_start))
        plot_curves(curve_path, [
            ("balanced loss", {"train": history["train_loss"], "val": history["val_loss"]}),
            ("accuracy", {"train bal": history["train_acc"], "val bal": history["val_balanced_acc"],
                          "val": history["val_acc"]}),
        ])
        sched.step(mv["loss_balanced"])
        if mv["loss_balanced"] < best[0]:
            best = (mv["loss_balanced"], epoch, {k: v.detach().clone() for k, v in model.state_dict().items()})
        elif epoch - best[1] >= args.patience:
            stopped = "early_stopping"
            break
        if time.time() > deadline:
            stopped = "time_budget"
            break

    model.load_state_dict(best[2])
    s_val = scores_of(model, data, val_idx)
    final = metrics(s_val, labels[val_idx], meta[val_idx])
    per_mode = {}
    for code, name in MODE_NAMES.items():
        sel = meta["mode"][val_idx] == code
        if sel.any():
            per_mode[name] = metrics(s_val[sel], labels[val_idx][sel], meta[val_idx][sel])

    tensors = export.tensors_from_model(model)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "wb") as f:
        f.write(export.serialize(tensors))
    # The exported tensors (raw-pixel conv1) must give the model's scores.
    chk = val_idx[:64]
    ref = export.forward_tensors(tensors, data.images(chk))
    err = float(np.max(np.abs(ref - s_val[:64]) / np.maximum(1.0, np.abs(ref))))
    log("tongs_train: wrote %s (export check: max rel. score difference %.2e)" % (args.out, err))

    report = {
        "model": args.out,
        "data": [os.path.abspath(d) for d in args.data],
        "manifests": [{k: s.manifest.get(k) for k in ("count", "positives", "negatives", "seed", "git_commit",
                                                        "objects", "config_hash")} for s in data.sets],
        "args": vars(args),
        "examples": len(data),
        "train_examples": int(train_idx.shape[0]),
        "train_positives": n_pos,
        "val_examples": int(val_idx.shape[0]),
        "val_objects": int(val_objects.shape[0]),
        "epoch_size": epoch_size,
        "best_epoch": best[1],
        "epochs_run": len(history["epoch"]),
        "stopped": stopped,
        "validation": final,
        "validation_per_mode": per_mode,
        "export_max_rel_error": err,
        "input_mean": [float(v) for v in mean],
        "history": history,
        "seconds": time.time() - t_start,
        "torch": torch.__version__,
        "threads": args.threads,
    }
    with open(report_path, "w") as f:
        json.dump(report, f, indent=2)
    log("tongs_train: val accuracy %.4f (balanced %.4f), precision@1 %.3f @5 %.3f @10 %.3f; report %s, curve %s"
        % (final["accuracy"], final["balanced_accuracy"], final["precision_at_1"], final["precision_at_5"],
           final["precision_at_10"], report_path, curve_path))
    return 0 if err < 1e-4 else 1
