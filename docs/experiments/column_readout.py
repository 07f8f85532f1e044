"""What a model trained with the column head (`train depth --column-weight W`) reads, on depth
sets with per-column labels: its window heads (what flies), the windows taken as the nearest
of the column head's columns (0–3, 2–5, 4–7), and the columns themselves — each scored with
the paper's metrics. Torch, batch 64, f32. A developer's aid, not part of the application
(docs/results-depth.md, round 11).

    python docs/experiments/column_readout.py MODEL DATA [DATA ...]
"""
import argparse

import numpy as np
import torch

from groundstation.perception import checkpoint
from groundstation.perception.nsidora import discretization_of
from groundstation.perception.windows import WINDOWS
from groundstation.training import to_batch
from groundstation.training.depth_data import DepthFrames
from groundstation.training.depth_metrics import evaluate_predictions


def _line(name: str, r: dict) -> str:
    dg = r["danger"]
    return (f"  {name:24s} {dg['precision']:.3f} / {dg['recall']:.3f} / {dg['f1']:.3f}  "
            f"{r['safe_f1']:.3f}  {r['decision_rmse_m']:.3f}  {r['top10_rmse_m']:.3f}")


@torch.inference_mode()
def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("model")
    p.add_argument("data", nargs="+")
    a = p.parse_args()
    model, ck = checkpoint.load(a.model)
    model.eval()
    disc = discretization_of(ck["config"])
    has_columns = model.column_head is not None
    for d in a.data:
        frames = DepthFrames([d], "all")
        win, col = [], []
        for s in range(0, len(frames), 64):
            x = to_batch([frames.image(i) for i in range(s, min(s + 64, len(frames)))])
            out = model(x, columns=True) if has_columns else (model(x), None)
            win.append(disc.decode(torch.sigmoid(out[0]).numpy(), "penalty"))
            if has_columns:
                col.append(disc.decode(torch.sigmoid(out[1]).numpy(), "penalty"))
        win = np.concatenate(win)
        print(f"{d} ({len(frames)} frames): danger P / R / F1, safe F1, decision RMSE, first-10")
        print(_line("window heads", evaluate_predictions(win, frames.labels, disc)))
        if not has_columns:
            continue
        col = np.concatenate(col)
        nearest = np.stack([col[:, c0:c1].min(1) for c0, c1 in WINDOWS], axis=1)
        print(_line("nearest of columns", evaluate_predictions(nearest, frames.labels, disc)))
        print(_line("both, the nearer", evaluate_predictions(np.minimum(win, nearest),
                                                            frames.labels, disc)))
        print(_line("columns themselves", evaluate_predictions(col, frames.columns, disc)))


if __name__ == "__main__":
    main()
