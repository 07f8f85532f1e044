"""The study's table rows (docs/experiments/heading_study.sh): best validation epoch and test
metrics of every run in OUTDIR. Usage: python3 docs/experiments/heading_table.py OUTDIR"""
import json
import sys
from pathlib import Path

import torch

out = Path(sys.argv[1])
for pt in sorted(out.glob("*.pt")):
    if not (out / f"{pt.stem}.eval.log").exists():
        continue  # still training
    meta = torch.load(pt, weights_only=True)["meta"]
    best = meta["best"]
    log = (out / f"{pt.stem}.eval.log").read_text().strip().splitlines()
    test = json.loads(log[-1]) if log and log[-1].startswith("{") else {}
    dirs = test.get("per_direction", {})
    print(f"| {pt.stem} | {meta['labeled']} | {best['epoch']} | {best['val_loss']:.3f} | "
          f"{best['val_angle_diff_rad']:.3f} | {100 * best['val_acc']:.1f} % | "
          f"{test.get('mse', float('nan')):.3f} | {test.get('angle_diff_rad', float('nan')):.3f} | "
          f"{100 * test.get('acc', float('nan')):.1f} % | "
          f"{100 * dirs.get('E', {}).get('acc', float('nan')):.0f} / "
          f"{100 * dirs.get('W', {}).get('acc', float('nan')):.0f} % |")
