"""Training the heading networks: ``groundstation train heading``.

One loop for every extractor × estimator of the thesis. Each step: a labeled batch (MSE,
Eq. 3.1); for the SSL estimator also one actor's ordered crops, unlabeled, under the temporal
triplet loss (Eq. 3.9) weighted by λ (Eq. 3.10). ``--labeled-fraction`` keeps the labels of
that share of the training crops (seeded); the SSL estimator still sees every sequence.
Augmentation as section 3.7: random crop (up to 20 % off each side), HSV jitter (H ±10,
S and V ±60), mirror with the angle mirrored. Validation after each epoch; the checkpoint with
the lowest validation supervised loss is kept (as the thesis selects), a resumable state
beside it.
"""
from __future__ import annotations

import datetime
import math
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from ..errors import UsageError
from ..perception import checkpoint
from . import resume, save_state, state_path, to_batch
from ..perception.heading import (HeadingNet, front_back_only, metrics, mirror,
                                  random_triplets, supervised_loss, temporal_triplet_loss, unit)
from .heading_data import CROP, MARGIN, HeadingCrops

HUE, SAT_VAL = 10, 60  # section 3.7
CUT = 0.2  # of the box, at most, off each side


def exact_crop(img: np.ndarray, size: int) -> np.ndarray:
    """The stored crop without its margin (the box as given), at the network's size."""
    m = int(round(CROP * MARGIN / (1 + 2 * MARGIN)))
    return cv2.resize(img[m:CROP - m, m:CROP - m], (size, size), interpolation=cv2.INTER_AREA)


def augment(img: np.ndarray, alpha: float, size: int, rng: np.random.Generator,
            flip: bool | None = None) -> tuple[np.ndarray, float]:
    """Section 3.7 on one stored crop: random crop, HSV jitter, mirror (and its angle)."""
    box = CROP / (1 + 2 * MARGIN)  # the box's size inside the stored crop
    m = CROP * MARGIN / (1 + 2 * MARGIN)
    x0, y0 = m + rng.uniform(-m, CUT * box), m + rng.uniform(-m, CUT * box)
    x1, y1 = CROP - m - rng.uniform(-m, CUT * box), CROP - m - rng.uniform(-m, CUT * box)
    img = cv2.resize(img[int(y0):int(math.ceil(y1)), int(x0):int(math.ceil(x1))], (size, size),
                     interpolation=cv2.INTER_AREA)
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV).astype(np.int16)
    hsv[..., 0] = (hsv[..., 0] + int(rng.integers(-HUE, HUE + 1))) % 180
    hsv[..., 1:] += rng.integers(-SAT_VAL, SAT_VAL + 1, 2).astype(np.int16)
    img = cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2BGR)
    if flip if flip is not None else rng.random() < 0.5:
        img, alpha = img[:, ::-1], float(mirror(alpha))
    return img, alpha



@torch.inference_mode()
def predict(model, crops: HeadingCrops, size: int, batch: int = 256) -> np.ndarray:
    """[cos, sin] of the angle each crop shows (no augmentation)."""
    model.eval()
    out = []
    for i in range(0, len(crops), batch):
        out.append(model(to_batch([exact_crop(im, size) for im in crops.images[i:i + batch]])))
    return torch.cat(out).numpy()


def split_val(crops: HeadingCrops) -> tuple[np.ndarray, np.ndarray]:
    """Indices of training and validation crops when no --val set is given: every 10th actor."""
    actors = np.unique(crops.actor)
    val_actors = actors[9::10] if len(actors) >= 10 else actors[-1:]
    val = np.isin(crops.actor, val_actors)
    return np.flatnonzero(~val), np.flatnonzero(val)


def train(args) -> dict:
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    torch.set_num_threads(args.threads or max(1, os.cpu_count() or 1))
    size = args.size
    config = {"extractor": args.extractor, "estimator": args.estimator, "size": size}
    model = HeadingNet(args.extractor, args.estimator, size).to(memory_format=torch.channels_last)
    data = HeadingCrops(args.data)
    if args.val:
        val = HeadingCrops(args.val)
        train_idx = np.arange(len(data))
    else:
        train_idx, val_idx = split_val(data)
        val = _subset(data, val_idx)
    if len(train_idx) == 0 or len(val) == 0:
        raise UsageError(f"{args.data}: need crops of at least two actors (one for validation) "
                         f"or a --val set")
    has_label = train_idx[np.isfinite(data.target[train_idx])]  # unlabeled crops: SSL only
    if len(has_label) == 0:
        raise UsageError(f"{args.data}: no labeled crops to train on (heading_rad is empty "
                         f"everywhere); add a labeled set")
    labeled = rng.permutation(has_label)[:max(1, int(round(args.labeled_fraction * len(has_label))))]
    in_train = set(train_idx.tolist())
    sequences = [s for s in data.sequences if len(s) >= 3 and s[0] in in_train]
    if args.estimator == "ssl" and not sequences:
        raise UsageError(f"{args.data}: the SSL estimator needs actor sequences of 3 or more crops")
    per_epoch = max(1, math.ceil(len(labeled) / args.batch)) if not args.steps_per_epoch \
        else args.steps_per_epoch
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    steps_total = args.epochs * per_epoch
    out = Path(args.out)
    state = state_path(out)
    start_epoch, best, history = resume(state, model, opt, args.resume)
    if start_epoch:
        rng = np.random.default_rng([args.seed, start_epoch])
    show = not args.quiet
    ssl = args.estimator == "ssl"
    for epoch in range(start_epoch, args.epochs):
        model.train()
        t0, seen, total, total_u = time.monotonic(), 0, 0.0, 0.0
        bar = None
        if show:
            from tqdm import tqdm
            bar = tqdm(total=per_epoch, desc=f"epoch {epoch + 1}/{args.epochs}", unit="step",
                       file=sys.stderr)
        for step in range(per_epoch):
            k = epoch * per_epoch + step
            for group in opt.param_groups:  # cosine decay, from the step alone (resumable)
                group["lr"] = args.lr * 0.5 * (1 + math.cos(math.pi * k / max(steps_total, 1)))
            pick = rng.choice(labeled, min(args.batch, len(labeled)), replace=len(labeled) < args.batch)
            if getattr(args, "augment", True):
                images, targets = zip(*(augment(data.images[i], data.target[i], size, rng)
                                        for i in pick))
            else:
                images, targets = [exact_crop(data.images[i], size) for i in pick], data.target[pick]
            x = to_batch(list(images))
            y = torch.from_numpy(unit(np.array(targets))).float()
            if ssl:
                seq = sequences[int(rng.integers(len(sequences)))][:args.sequence]
                flip = bool(rng.random() < 0.5)  # one mirror for the whole sequence
                u_images = [augment(data.images[i], 0.0, size, rng, flip)[0] for i in seq]
                pred = model(torch.cat([x, to_batch(u_images)]))
                loss_s = supervised_loss(pred[:len(pick)], y)
                loss_u = temporal_triplet_loss(pred[len(pick):], random_triplets(
                    len(seq), args.triplets, rng), args.epsilon)
                loss = loss_s + args.lam * loss_u
                total_u += loss_u.item() * len(pick)
            else:
                loss_s = loss = supervised_loss(model(x), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss_s.item() * len(pick)
            seen += len(pick)
            if bar:
                bar.update(1)
                bar.set_postfix(loss=f"{total / seen:.4f}")
        if bar:
            bar.close()
        pred = predict(model, val, size)
        m = metrics(pred, val.target)
        record = {"epoch": epoch + 1, "train_loss": total / max(seen, 1),
                  "train_unsupervised": total_u / max(seen, 1) if ssl else None,
                  "images_per_s": seen / max(time.monotonic() - t0, 1e-9),
                  "val_loss": m["mse"], "val_angle_diff_rad": m["angle_diff_rad"],
                  "val_acc": m["acc"], "val_side_acc": m["side_acc"],
                  "val_axis_acc": m["axis_acc"]}
        history.append(record)
        if m["mse"] < best:
            best = m["mse"]
            checkpoint.save(out, "heading", model, config, _meta(args, record, history, len(data),
                                                                 len(labeled)))
        save_state(state, model, opt, epoch + 1, best, history)
        if show:
            print(f"epoch {epoch + 1}: loss {record['train_loss']:.4f}, val MSE {m['mse']:.4f}, "
                  f"AngleDiff {m['angle_diff_rad']:.3f} rad, Acc {100 * m['acc']:.1f} % "
                  f"(side views {_percent(m['side_acc'])}, "
                  f"front and back {_percent(m['axis_acc'])}), "
                  f"{record['images_per_s']:.0f} labeled crops/s", file=sys.stderr, flush=True)
    best_record = min(history, key=lambda r: r["val_loss"]) if history else {}
    warning = front_back_only_warning(best_record)
    if warning:
        print(warning, file=sys.stderr, flush=True)
    return best_record


def _percent(share) -> str:
    return "—" if share is None else f"{100 * share:.0f} %"


def front_back_only_warning(record: dict) -> str | None:
    """A line for a run whose best epoch still tells front from back only (every run passes
    through that state; docs/results-heading.md saw runs stay in it for 384,000 crops)."""
    side, axis = record.get("val_side_acc"), record.get("val_axis_acc")
    if not front_back_only(side, axis):
        return None
    return (f"warning: the model tells front from back but not yet left from right (side views "
            f"{_percent(side)} Acc, front and back {_percent(axis)}): train "
            f"longer (--epochs, --steps-per-epoch) or with --estimator ssl, which left that "
            f"state sooner in our runs")


def _subset(crops: HeadingCrops, idx: np.ndarray) -> HeadingCrops:
    sub = object.__new__(HeadingCrops)
    sub.rows = [crops.rows[i] for i in idx]
    for name in ("images", "heading", "bearing", "target", "actor"):
        setattr(sub, name, getattr(crops, name)[idx])
    sub.sequences = []
    return sub


def _meta(args, record, history, crops, labeled) -> dict:
    return {"command": " ".join(["groundstation", "train", "heading", *sys.argv[3:]])
            if len(sys.argv) > 2 and sys.argv[1:3] == ["train", "heading"] else "",
            "data": [str(d) for d in args.data], "val": [str(d) for d in (args.val or [])],
            "crops": crops, "labeled": labeled, "labeled_fraction": args.labeled_fraction,
            "seed": args.seed, "epochs": args.epochs, "lambda": args.lam, "epsilon": args.epsilon,
            "date": datetime.date.today().isoformat(), "best": record, "history": history}
