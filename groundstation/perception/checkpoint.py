"""Model files: saved and loaded the one safe way, with every way they go wrong named.

A checkpoint is a ``torch.save`` of a plain dict::

    {"format": "groundstation-checkpoint", "version": 1, "arch": "nsidora",
     "config": {...}, "state_dict": {...}, "meta": {...}}

It is always read with ``torch.load(..., weights_only=True)`` (tensors and plain containers
only: a file cannot run code), then checked: the right format, an architecture this
groundstation knows (``register``), a state dict whose names and shapes match the model that
architecture builds from the file's config.
"""
from __future__ import annotations

import importlib
import pickle
import zipfile
from pathlib import Path
from typing import Callable

import torch

from ..errors import UsageError

FORMAT, VERSION = "groundstation-checkpoint", 1
_ARCHS: dict[str, Callable[[dict], torch.nn.Module]] = {}


class CheckpointError(UsageError):
    pass


def register(arch: str, build: Callable[[dict], torch.nn.Module]) -> None:
    """Make ``arch`` loadable: ``build(config)`` returns an untrained model."""
    _ARCHS[arch] = build


def known_archs() -> list[str]:
    return sorted(_ARCHS)


def save(path: str | Path, arch: str, model: torch.nn.Module, config: dict,
         meta: dict | None = None) -> None:
    """Write atomically: a crash mid-write leaves the old file, never half a new one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".partial")
    torch.save({"format": FORMAT, "version": VERSION, "arch": arch, "config": dict(config),
                "state_dict": model.state_dict(), "meta": dict(meta or {})}, tmp)
    tmp.replace(path)


def load(path: str | Path, expect: str | None = None) -> tuple[torch.nn.Module, dict]:
    """The model (eval mode) and the checkpoint dict, or a CheckpointError saying what is wrong
    with the file and what to do."""
    for module in (".nsidora", ".heading", ".people_net"):  # registers the architectures that ship
        importlib.import_module(module, __package__)

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such model file" if not path.exists() else
                              f"{path}: not a file")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive
        raise CheckpointError(f"{path}: not a torch checkpoint (not a zip archive: truncated, "
                              f"or another kind of file)")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except (zipfile.BadZipFile, EOFError, RuntimeError) as e:
        raise CheckpointError(f"{path}: not a complete checkpoint (truncated or not a torch "
                              f"file: {str(e).splitlines()[0]}); train it again or copy it "
                              f"again") from None
    except pickle.UnpicklingError as e:
        raise CheckpointError(f"{path}: refused: the file holds objects, not just tensors and "
                              f"plain data ({type(e).__name__}); only checkpoints written by "
                              f"groundstation load") from None
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{path}: cannot read the model file ({e})") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a groundstation checkpoint (a bare state dict or "
                              f"another program's file); save it with groundstation's trainer")
    if ck.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {ck.get('version')!r}, this "
                              f"groundstation reads version {VERSION}")
    arch = ck.get("arch")
    if expect is not None and arch != expect:
        raise CheckpointError(f"{path}: a {arch!r} model where a {expect!r} model is needed")
    if arch not in _ARCHS:
        known = ", ".join(known_archs()) or "none yet"
        raise CheckpointError(f"{path}: unknown architecture {arch!r}; this groundstation "
                              f"knows: {known}")
    config, state = ck.get("config"), ck.get("state_dict")
    if not isinstance(config, dict) or not isinstance(state, dict):
        raise CheckpointError(f"{path}: the checkpoint lacks its config or weights")
    try:
        model = _ARCHS[arch](config)
    except (TypeError, ValueError, KeyError) as e:
        raise CheckpointError(f"{path}: its {arch} config does not build a model ({e})") from None
    want = model.state_dict()
    missing = sorted(set(want) - set(state))
    extra = sorted(set(state) - set(want))
    if missing or extra:
        raise CheckpointError(f"{path}: weights do not fit the {arch} model (missing "
                              f"{missing[:3]}, unexpected {extra[:3]}); was it trained by "
                              f"another version?")
    for name, tensor in want.items():
        got = state[name]
        if not isinstance(got, torch.Tensor) or got.shape != tensor.shape:
            shape = tuple(got.shape) if isinstance(got, torch.Tensor) else type(got).__name__
            raise CheckpointError(f"{path}: {name} has shape {shape}, the {arch} model needs "
                                  f"{tuple(tensor.shape)}")
        if got.is_floating_point() and not torch.isfinite(got).all():
            raise CheckpointError(f"{path}: {name} holds NaN or infinite weights; the training "
                                  f"diverged")
    model.load_state_dict(state)
    model.eval()
    return model, ck
