"""Training the obstacle-distance networks: ``groundstation train depth``.

One loop for NSIDOR-Net (ordinal or CORAL head, any discretization) and the two-stream
baseline; it runs as one process or under ``torchrun --nproc_per_node=N`` (DDP, gloo on the
CPU, NCCL on GPUs) without change. Rank 0 validates each epoch, keeps the best checkpoint
(lowest validation decision-area RMSE) and a resumable state beside it.
"""
from __future__ import annotations

import datetime
import json
import math
import os
import random
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, Dataset
from torch.utils.data.distributed import DistributedSampler

from ..errors import UsageError
from ..perception import checkpoint
from . import init_from, resume, save_state, state_path
from ..perception.discretization import Discretization
from ..perception.nsidora import build, flow_input, ordinal_loss
from .depth_data import DepthFrames
from .depth_metrics import evaluate_predictions


class TorchFrames(Dataset):
    """(image, [flow | previous image, motion,] distances) samples, the distances the three
    windows' then the ``COLUMNS`` columns' (NaN where the set has none); ``augment`` mirrors
    (reversing both, and the motion's sideways speed and yaw rate), jitters brightness and
    contrast and casts a colour (a gain per channel: white balance differs from camera to
    camera and room to room; a frame and its previous alike)."""

    def __init__(self, frames: DepthFrames, two_stream: bool, augment: bool, seed: int,
                 motion: bool = False):
        self.frames, self.two_stream, self.augment = frames, two_stream, augment
        self.seed, self.motion = seed, motion
        self._rng = None

    def __len__(self):
        return len(self.frames)

    def rng(self) -> np.random.Generator:
        # One stream per process, seeded by torch's per-worker seed: the draws differ from
        # epoch to epoch yet repeat from run to run (the sampler's order is seeded too).
        if self._rng is None:
            self._rng = np.random.default_rng([self.seed, torch.initial_seed() % 2**32])
        return self._rng

    def __getitem__(self, i):
        rng = self.rng() if self.augment else None
        img = self.frames.image(i)
        y = np.concatenate([self.frames.labels[i], self.frames.columns[i]])
        before = self.frames.image(self.frames.previous(i)) \
            if self.two_stream or self.motion else None
        flow = flow_input(before, img) if self.two_stream else None
        prev = before if self.motion else None
        motion = self.frames.motion(i) if self.motion else None
        if rng is not None:
            if rng.random() < 0.5:
                img = img[:, ::-1]
                y = np.concatenate([y[:3][::-1], y[3:][::-1]])
                if flow is not None:
                    flow = flow[:, ::-1].copy()
                    flow[..., 1] = (0.5 - flow[..., 1]) % 1.0  # the flow's angle mirrors too
                if prev is not None:
                    prev = prev[:, ::-1]
                    motion = motion * np.array([1, -1, -1, 1], np.float32)
            gain = rng.uniform(0.75, 1.25) * rng.uniform(0.9, 1.1, 3).astype(np.float32)
            offset = rng.uniform(-20, 20)
            img = np.clip(img.astype(np.float32) * gain + offset, 0, 255)
            if prev is not None:
                prev = np.clip(prev.astype(np.float32) * gain + offset, 0, 255)
        out = [_chw(img)]
        if flow is not None:
            out.append(torch.from_numpy(np.ascontiguousarray(flow)).permute(2, 0, 1))
        if prev is not None:
            out += [_chw(prev), torch.from_numpy(motion)]
        out.append(torch.from_numpy(y))
        return tuple(out)


def _inputs(batch) -> list[torch.Tensor]:
    """A batch's network inputs (all but the labels), the pictures channels-last."""
    return [b.contiguous(memory_format=torch.channels_last) if b.dim() == 4 else b
            for b in batch[:-1]]


def _chw(bgr: np.ndarray) -> torch.Tensor:
    """H×W×3 BGR (0–255) → 3×H×W RGB float in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(bgr[:, :, ::-1]).astype(np.float32) / 255.0
                            ).permute(2, 0, 1)


def _setup_distributed() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return (dist.get_rank() if world > 1 else 0), world


def predict(model, batch, disc: Discretization, kind: str, decoder: str = "penalty"):
    """Distances (B×3, metres) and, for ordinal models, the probabilities (B×3×(K−1))."""
    if kind == "two-stream":
        return torch.exp(model(*batch)) - disc.delta, None
    probs = torch.sigmoid(model(*batch))
    d = torch.from_numpy(disc.decode(probs.numpy(), decoder))
    return d, probs


def loader_workers(asked: int | None, cores: int, world: int) -> int:
    """``--workers``, or by default 1, and 0 for DDP ranks of one core each: two ranks with a
    loader each on 2 cores trained at 237 images/s, loading in the ranks at 268 (Zen 5,
    fifty-third session)."""
    if asked is not None:
        return asked
    return 0 if world > 1 and cores <= 1 else 1


def train(args) -> dict:
    rank, world = _setup_distributed()
    torch.manual_seed(args.seed + rank)
    random.seed(args.seed + rank)
    np.random.seed(args.seed + rank)
    cores = max(1, len(os.sched_getaffinity(0)) // world)  # taskset-aware
    torch.set_num_threads(cores)
    n_workers = loader_workers(args.workers, cores, world)
    disc = Discretization(args.discretization)
    kind = args.model
    config = {"model": kind, "K": disc.K, "head": args.head,
              "discretization": {"strategy": disc.strategy, "K": disc.K, "d_low": disc.d_low,
                                 "d_high": disc.d_high, "D0": disc.D0, "DK": disc.DK}}
    column_weight, motion, width = args.column_weight, args.motion, args.width
    # NSIDOR-Net's own options: (flag, asked, config key and value, why two-stream has none)
    variants = (("--motion", motion, "motion", True, "gives NSIDOR-Net the previous frame and "
                 "the drone's motion; the two-stream model has its own"),
                ("--column-weight", column_weight, "columns", True, "teaches NSIDOR-Net's "
                 "column head; the two-stream model has none"),
                ("--fine", args.fine, "fine", True, "changes NSIDOR-Net's own feature map; "
                 "the two-stream model has none"),
                ("--width", width != 1, "width", width, "widens NSIDOR-Net; the two-stream "
                 "model has its own streams"),
                ("--correlate", args.correlate, "correlate", True, "hands NSIDOR-Net the "
                 "correlation of two frames; the two-stream model has its own optical flow"))
    for flag, asked, key, value, why in variants:
        if asked:
            if kind == "two-stream":
                raise UsageError(f"{flag} {why}: leave it out")
            config[key] = value
    if args.correlate:
        config["motion"] = motion = True  # the same inputs: the previous frame, the motion
        if args.fine:
            raise UsageError("--correlate keeps the paper's 128×5×8 features, which --fine "
                             "changes: leave out one of them")
    if args.fine and column_weight:
        raise UsageError("--fine changes NSIDOR-Net's feature map to 16 columns, which the "
                         "column head does not read: leave out --column-weight with it")
    model = build(config)  # as a checkpoint of this config is loaded back
    if args.init:
        init_from(model, args.init, config,
                  "pass the matching --model/--head/--discretization")
    model = model.to(memory_format=torch.channels_last)
    device = "cpu"  # autocast's device type; the model stays on the CPU here
    train_set = DepthFrames(args.data, "train")
    val_set = DepthFrames(args.data, "val")
    if len(train_set) == 0 or len(val_set) == 0:
        raise UsageError(f"{args.data}: need frames in both the training and the validation "
                         f"split (every 10th flight); make a larger set")
    if column_weight and not np.isfinite(train_set.columns).any():
        raise UsageError(f"{args.data}: --column-weight needs per-column labels (col0…col7), "
                         f"which sets rendered before this version lack; render the set again "
                         f"or leave --column-weight out")
    if args.max_steps:
        train_set.keep_first(args.max_steps * args.batch * world)
    ds = TorchFrames(train_set, kind == "two-stream", True, args.seed, motion)
    sampler = DistributedSampler(ds, world, rank, shuffle=True, seed=args.seed) \
        if world > 1 else None
    loader = DataLoader(ds, batch_size=args.batch, shuffle=sampler is None, sampler=sampler,
                        num_workers=n_workers, drop_last=True,
                        generator=torch.Generator().manual_seed(args.seed),
                        persistent_workers=n_workers > 0)
    net = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    per_epoch = max(1, min(len(loader), args.max_steps or len(loader)))
    steps_total = args.epochs * per_epoch

    def lr_at(step: int) -> float:  # warm-up then cosine, from the step alone (resumable)
        u = step / max(steps_total, 1)
        return args.lr * (u / 0.1 if u < 0.1 else 0.5 * (1 + math.cos(math.pi * (u - 0.1) / 0.9)))
    out = Path(args.out)
    state = state_path(out)
    start_epoch, best, history = resume(state, model, opt, args.resume)
    show = rank == 0 and not args.quiet
    for epoch in range(start_epoch, args.epochs):
        if sampler is not None:
            sampler.set_epoch(epoch)
        net.train()
        t0, seen, total = time.monotonic(), 0, 0.0
        bar = None
        if show:
            from tqdm import tqdm
            bar = tqdm(total=len(loader), desc=f"epoch {epoch + 1}/{args.epochs}", unit="step",
                       file=sys.stderr)
        for step, batch in enumerate(loader):
            y_all = batch[-1]
            known_all = torch.isfinite(y_all)  # a recording's side windows may have no label
            y_all = torch.where(known_all, y_all, torch.ones_like(y_all))
            y, known = y_all[:, :3], known_all[:, :3]
            with torch.autocast(device, dtype=torch.bfloat16, enabled=args.bf16):
                if kind == "two-stream":
                    out_ = net(*_inputs(batch)).float()
                    err = torch.nn.functional.smooth_l1_loss(
                        out_, torch.log(y.clamp(disc.D0, disc.DK) + disc.delta),
                        reduction="none")
                    loss = (err * known).sum() / known.sum().clamp(min=1)
                else:
                    x = _inputs(batch)
                    logits, col_logits = net(*x, columns=True) if column_weight \
                        else (net(*x), None)
                    loss = ordinal_loss(logits.float(), torch.from_numpy(disc.targets(y.numpy())),
                                        known)
                    if col_logits is not None:  # the column head's, beside the windows'
                        loss = loss + column_weight * ordinal_loss(
                            col_logits.float(),
                            torch.from_numpy(disc.targets(y_all[:, 3:].numpy())),
                            known_all[:, 3:])
            for group in opt.param_groups:
                group["lr"] = lr_at(epoch * per_epoch + step)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.item() * len(y)
            seen += len(y)
            if bar:
                bar.update(1)
                bar.set_postfix(loss=f"{total / seen:.3f}")
            if args.max_steps and step + 1 >= args.max_steps:
                break
        if bar:
            bar.close()
        record = {"epoch": epoch + 1, "train_loss": total / max(seen, 1),
                  "images_per_s": seen * world / max(time.monotonic() - t0, 1e-9)}
        if rank == 0:
            metrics = validate(model, val_set, disc, kind, args)
            record.update(metrics)
            history.append(record)
            score = metrics["decision_rmse_m"]
            if score < best:
                best = score
                checkpoint.save(out, "two-stream" if kind == "two-stream" else "nsidora",
                                model, config, _meta(args, record, history))
            save_state(state, model, opt, epoch + 1, best, history)
            if not args.quiet:
                print(f"epoch {epoch + 1}: loss {record['train_loss']:.4f}, "
                      f"val decision RMSE {metrics['decision_rmse_m']:.3f} m, danger F1 "
                      f"{metrics['danger_f1']:.3f}, safe F1 {metrics['safe_f1']:.3f}, "
                      f"{record['images_per_s']:.0f} images/s", file=sys.stderr, flush=True)
        if world > 1:
            dist.barrier()
    if world > 1:
        dist.destroy_process_group()
    return history[-1] if history else {}


@torch.inference_mode()
def validate(model, frames: DepthFrames, disc, kind, args) -> dict:
    model.eval()
    # (TwoStreamNet's ``motion`` is its motion stream, not this flag)
    ds = TorchFrames(frames, kind == "two-stream", False, 0,
                     kind != "two-stream" and model.motion)
    loader = DataLoader(ds, batch_size=64, num_workers=0)
    preds, trues = [], []
    for batch in loader:
        inputs = _inputs(batch)
        d, _ = predict(model, inputs, disc, kind,
                       "coral" if getattr(args, "head", "ordinal") == "coral" else "penalty")
        preds.append(d.numpy())
        trues.append(batch[-1][:, :3].numpy())
    model.train()
    return evaluate_predictions(np.concatenate(preds), np.concatenate(trues), disc)


def _meta(args, record, history) -> dict:
    return {"command": " ".join([Path(sys.argv[0]).name] + sys.argv[1:]),
            "seed": args.seed, "data": [str(d) for d in args.data],
            "init": args.init,
            "date": datetime.date.today().isoformat(), "epochs": record["epoch"],
            "val": {k: v for k, v in record.items() if isinstance(v, (int, float))},
            "history": json.dumps(history)}
