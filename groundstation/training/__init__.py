"""Training data and trainers for the perception networks."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import torch


def to_batch(images) -> torch.Tensor:
    """BGR uint8 images (crops or frames, one size) → N×3×H×W RGB float in [0, 1],
    channels-last: what the networks train on."""
    x = torch.from_numpy(np.ascontiguousarray(np.stack(images)[..., ::-1]))
    return x.permute(0, 3, 1, 2).float().div_(255.0).contiguous(memory_format=torch.channels_last)


def init_from(model, path: str, config: dict, fix: str, expect: str | None = None) -> None:
    """``--init``: load ``path``'s weights into ``model`` for fine-tuning, or a one-line error
    (ending in ``fix``) when the checkpoint's ``config`` differs from this run's."""
    from ..errors import UsageError
    from ..perception import checkpoint
    _, ck = checkpoint.load(path, expect=expect)
    theirs = {k: ck["config"].get(k) for k in config}
    if theirs != config:
        diff = ", ".join(f"{k}: {theirs[k]} here {config[k]}" for k in config
                         if theirs[k] != config[k])
        raise UsageError(f"{path}: --init needs a checkpoint of the same model ({diff}); {fix}")
    model.load_state_dict(ck["state_dict"])


def state_path(out) -> Path:
    """Where a trainer keeps its resumable state: beside the checkpoint, ``.state`` added."""
    out = Path(out)
    return out.with_name(out.name + ".state")


def resume(path: Path, model, opt, wanted: bool) -> tuple[int, float, list]:
    """(first epoch, best score, history) — from the state at ``path`` when ``wanted`` and it
    exists (the model and optimizer loaded from it), else a fresh start."""
    if not (wanted and path.exists()):
        return 0, math.inf, []
    st = torch.load(path, map_location="cpu", weights_only=True)
    model.load_state_dict(st["model"])
    opt.load_state_dict(st["opt"])
    return st["epoch"], st["best"], json.loads(st["history"])


def save_state(path: Path, model, opt, epoch: int, best: float, history: list) -> None:
    torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "epoch": epoch,
                "best": best, "history": json.dumps(history)}, path)


def read_labels(data, kind: str, required, row, file: str = "labels.csv"):
    """The rows of ``data``/``file`` (a data set of ``groundstation dataset <kind>``), each
    made by ``row(fields)``, with one-line errors naming the file, the row and what to do."""
    import csv

    from ..errors import UsageError
    path = Path(data) / file
    if not path.exists():
        raise UsageError(f"{data}: no {file} here; make a set with `groundstation dataset "
                         f"{kind} --out {data}`")
    rows = []
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        missing = set(required) - set(reader.fieldnames or ())
        if missing:
            raise UsageError(f"{path}: missing columns {sorted(missing)} (need at least "
                             f"{', '.join(required)})")
        for i, r in enumerate(reader):
            try:
                rows.append(row(r))
            except (ValueError, KeyError) as e:
                raise UsageError(f"{path}: row {i + 2}: {e}") from None
    return rows
