"""``groundstation train people``: the learned person detector (``perception.people_net``).

Adam with cosine decay, batch 32, the CenterNet losses (focal heat + L1 regression at the
centres). Augmentation: a random zoom (1–1.3×, people nearer than the data has them), a
horizontal mirror (boxes mirrored), HSV jitter. Validation after each epoch (average precision
at IoU 0.5, ``evaluation.people``); the checkpoint with the best AP is kept, with its meta
(command, data, seed, date, history); ``--resume`` continues an interrupted run.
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
from ..perception.people_net import HEIGHT, WIDTH, PeopleNet, loss, targets
from . import init_from, resume, save_state, state_path, to_batch
from .people_data import PeopleFrames

HUE, SAT_VAL = 10, 50


def augment(img: np.ndarray, boxes: np.ndarray, rng: np.random.Generator
            ) -> tuple[np.ndarray, np.ndarray]:
    """Zoom, mirror, HSV jitter of one 256×160 frame and its K×4 boxes."""
    z = float(rng.uniform(1.0, 1.3))
    cw, ch = WIDTH / z, HEIGHT / z
    x0, y0 = float(rng.uniform(0, WIDTH - cw)), float(rng.uniform(0, HEIGHT - ch))
    M = np.array([[z, 0, -x0 * z], [0, z, -y0 * z]], np.float32)
    img = cv2.warpAffine(img, M, (WIDTH, HEIGHT), flags=cv2.INTER_LINEAR)
    b = (boxes - [x0, y0, x0, y0]) * z
    b[:, [0, 2]] = b[:, [0, 2]].clip(0, WIDTH)
    b[:, [1, 3]] = b[:, [1, 3]].clip(0, HEIGHT)
    keep = (b[:, 2] - b[:, 0] >= 2) & (b[:, 3] - b[:, 1] >= 4)
    b = b[keep]
    if rng.random() < 0.5:
        img = img[:, ::-1]
        b = np.stack([WIDTH - b[:, 2], b[:, 1], WIDTH - b[:, 0], b[:, 3]], 1) if len(b) else b
    hsv = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_BGR2HSV).astype(np.int16)
    hsv[..., 0] = (hsv[..., 0] + int(rng.integers(-HUE, HUE + 1))) % 180
    hsv[..., 1:] += rng.integers(-SAT_VAL, SAT_VAL + 1, 2).astype(np.int16)
    return cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2BGR), b



def train(args) -> dict:
    from ..evaluation.people import score_model
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    torch.set_num_threads(args.threads or max(1, os.cpu_count() or 1))
    config = {"width": args.width}
    model = PeopleNet(args.width).to(memory_format=torch.channels_last)
    if getattr(args, "init", None):
        init_from(model, args.init, config, "pass the same --width", expect="people")
    sets = [PeopleFrames(d) for d in args.data]
    images = np.concatenate([s.images for s in sets])
    boxes = [b for s in sets for b in s.boxes]
    if not len(images):
        raise UsageError(f"{args.data[0]}: no frames to train on")
    val = PeopleFrames(args.val) if args.val else None
    if val is None or not len(val):
        raise UsageError("train people needs a --val set (frames of other maps or seeds)")
    per_epoch = args.steps_per_epoch or max(1, math.ceil(len(images) / args.batch))
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    steps_total = args.epochs * per_epoch
    out = Path(args.out)
    state = state_path(out)
    start_epoch, best, history = resume(state, model, opt, args.resume)
    best = -best if start_epoch else -math.inf  # the state keeps −AP (lower is better there)
    if start_epoch:
        rng = np.random.default_rng([args.seed, start_epoch])
    for epoch in range(start_epoch, args.epochs):
        model.train()
        t0, seen, total_h, total_r = time.monotonic(), 0, 0.0, 0.0
        bar = None
        if not args.quiet:
            from tqdm import tqdm
            bar = tqdm(total=per_epoch, desc=f"epoch {epoch + 1}/{args.epochs}", unit="step",
                       file=sys.stderr)
        for step in range(per_epoch):
            k = epoch * per_epoch + step
            for group in opt.param_groups:  # cosine decay from the step alone (resumable)
                group["lr"] = args.lr * 0.5 * (1 + math.cos(math.pi * k / max(steps_total, 1)))
            pick = rng.choice(len(images), min(args.batch, len(images)), replace=False)
            frames, heat, reg, mask = [], [], [], []
            for i in pick:
                img, b = augment(images[i], boxes[i], rng) if args.augment else (images[i], boxes[i])
                h, r, m = targets(b)
                frames.append(img)
                heat.append(h)
                reg.append(r)
                mask.append(m)
            out_t = model(to_batch(frames))
            lh, lr_ = loss(out_t, *(torch.from_numpy(np.stack(a)) for a in (heat, reg, mask)))
            total_loss = lh + lr_
            opt.zero_grad(set_to_none=True)
            total_loss.backward()
            opt.step()
            total_h += lh.item() * len(pick)
            total_r += lr_.item() * len(pick)
            seen += len(pick)
            if bar:
                bar.update(1)
                bar.set_postfix(heat=f"{total_h / seen:.3f}", box=f"{total_r / seen:.3f}")
        if bar:
            bar.close()
        model.eval()
        sc = score_model(model, val)
        record = {"epoch": epoch + 1, "train_heat_loss": total_h / max(seen, 1),
                  "train_box_loss": total_r / max(seen, 1),
                  "frames_per_s": seen / max(time.monotonic() - t0, 1e-9), **{
                      f"val_{k}": v for k, v in sc.items()}}
        history.append(record)
        if sc["ap50"] > best:
            best = sc["ap50"]
            checkpoint.save(out, "people", model, config, _meta(args, record, history, len(images)))
        save_state(state, model, opt, epoch + 1, -best, history)
        if not args.quiet:
            print(f"epoch {epoch + 1}: heat {record['train_heat_loss']:.3f}, box "
                  f"{record['train_box_loss']:.3f}, val AP50 {100 * sc['ap50']:.1f} %, precision "
                  f"{100 * sc['precision']:.1f} %, recall {100 * sc['recall']:.1f} %, "
                  f"{record['frames_per_s']:.0f} frames/s", file=sys.stderr, flush=True)
    return max(history, key=lambda r: r["val_ap50"]) if history else {}


def _meta(args, record, history, frames) -> dict:
    return {"command": " ".join(["groundstation", "train", "people", *sys.argv[3:]])
            if len(sys.argv) > 2 and sys.argv[1:3] == ["train", "people"] else "",
            "data": [str(d) for d in args.data], "val": str(args.val), "frames": frames,
            "init": getattr(args, "init", None),
            "seed": args.seed, "epochs": args.epochs, "threshold": 0.35,
            "date": datetime.date.today().isoformat(), "best": record, "history": history}
