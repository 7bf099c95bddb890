"""Writes models/PROVENANCE.md from a trainer report (the numbers are copied, never typed):

  /usr/bin/python3 -m tongs_train.provenance models/default.json \\
      --datagen-command "tongs datagen ..." --train-command "tongs train ..." > models/PROVENANCE.md
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys


def fmt(v, digits=4):
    return ("%." + str(digits) + "f") % v if isinstance(v, float) else str(v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("report")
    ap.add_argument("--datagen-command", required=True)
    ap.add_argument("--train-command", required=True)
    ap.add_argument("--note", default="")
    a = ap.parse_args(argv)
    r = json.load(open(a.report))
    model = r["model"]
    sha = hashlib.sha256(open(model, "rb").read()).hexdigest() if os.path.exists(model) else "?"
    v = r["validation"]
    out = []
    w = out.append
    w("# Provenance of the shipped model\n")
    w("`%s` — GPD's 15-channel LeNet (nn/lenet.h), trained by tongs' own pipeline "
      "(docs/training.md) on procedural primitives only (sim/scene.h: boxes, cylinders, spheres, "
      "ellipsoids); no mesh file, no third-party weights.\n" % os.path.basename(model))
    w("- sha256: `%s`" % sha)
    for m in r["manifests"]:
        w("- dataset: %s examples (%s positive, %s negative), seed %s, config hash %s, "
          "generated at commit `%s`, objects: %s"
          % (m.get("count"), m.get("positives"), m.get("negatives"), m.get("seed"), m.get("config_hash"),
             m.get("git_commit"), m.get("objects")))
    w("- used for training: %d examples (%d positive) incl. symmetry twins; validation: %d candidates "
      "(no twins) on %d held-out objects (split by object)"
      % (r["train_examples"], r["train_positives"], r["val_examples"], r["val_objects"]))
    w("- training: seed %d, %d epoch(s) run of %d balanced examples, best epoch %d, stopped by %s, "
      "%.0f s wall on %d thread(s), torch %s"
      % (r["args"]["seed"], r["epochs_run"], r["epoch_size"], r["best_epoch"], r["stopped"], r["seconds"],
         r["threads"], r["torch"]))
    w("- export check: max relative score difference trainer vs exported tensors %.2e\n" % r["export_max_rel_error"])
    w("## Commands\n")
    w("```\n%s\n%s\n```\n" % (a.datagen_command, a.train_command))
    w("## Validation (held-out objects)\n")
    w("| set | candidates | positives | accuracy | balanced acc. | precision | recall | P@1 | P@5 | P@10 | random P@1 / P@5 / P@10 |")
    w("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = [("all", v)] + list(r.get("validation_per_mode", {}).items())
    for name, m in rows:
        w("| %s | %d | %d | %s | %s | %s | %s | %s | %s | %s | %s / %s / %s |"
          % (name, m["examples"], m["positives"], fmt(m["accuracy"]), fmt(m["balanced_accuracy"]),
             fmt(m["precision"]), fmt(m["recall"]), fmt(m["precision_at_1"], 3), fmt(m["precision_at_5"], 3),
             fmt(m["precision_at_10"], 3), fmt(m["random_precision_at_1"], 3), fmt(m["random_precision_at_5"], 3),
             fmt(m["random_precision_at_10"], 3)))
    w("\nP@k: per held-out (scene, mode), the share of positives among the k best-scored candidates "
      "(datagen keeps a class-balanced subset of at most 24 candidates per scene and mode, so the "
      "random baseline is that subset's positive rate, not the raw candidate pool's).\n")
    w("## Learning curve\n")
    w("![learning curve](%s)\n" % os.path.basename(os.path.splitext(model)[0] + ".png"))
    h = r["history"]
    w("| epoch | train bal. loss | val bal. loss | val acc. | val bal. acc. | wall s |")
    w("|---|---|---|---|---|---|")
    for i in range(len(h["epoch"])):
        w("| %d | %.4f | %.4f | %.4f | %.4f | %.0f |" % (h["epoch"][i], h["train_loss"][i], h["val_loss"][i],
                                                         h["val_acc"][i], h["val_balanced_acc"][i], h["seconds"][i]))
    if a.note:
        w("\n" + a.note)
    sys.stdout.write("\n".join(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
