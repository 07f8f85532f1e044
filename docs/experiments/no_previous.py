"""A depth set's copy in which no frame has a previous one: each frame's ``seq`` is doubled,
so `DepthFrames.previous` finds none and gives the frame itself. Trained with `train depth
--motion`, the motion variant then sees each frame twice, no motion, and the drone's height:
a height-only input with no new code (docs/results-depth.md, round 16). The frames are
linked, not copied; flights keep their numbers, so the validation split is the source's.
A developer's aid, not part of the application.

    python docs/experiments/no_previous.py SRC DST [SRC DST ...]
"""
import csv
import sys
from pathlib import Path


def copy(src: Path, dst: Path) -> int:
    dst.mkdir(exist_ok=True)
    for extra in src.iterdir():  # frames/, info.json, ...: linked
        if extra.name != "labels.csv" and not (dst / extra.name).exists():
            (dst / extra.name).symlink_to(extra.resolve())
    n = 0
    with (src / "labels.csv").open() as f, (dst / "labels.csv").open("w", newline="") as g:
        rows, out = csv.reader(f), csv.writer(g)
        head = next(rows)
        out.writerow(head)
        k = head.index("seq")
        for row in rows:
            row[k] = str(int(row[k]) * 2)
            out.writerow(row)
            n += 1
    return n


if __name__ == "__main__":
    args = sys.argv[1:]
    if not args or len(args) % 2:
        sys.exit("usage: no_previous.py SRC DST [SRC DST ...]")
    for src, dst in zip(args[::2], args[1::2]):
        print(dst, copy(Path(src), Path(dst)), "frames")
