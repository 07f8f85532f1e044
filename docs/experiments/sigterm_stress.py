"""SIGTERM to `eval missions --jobs 2 --record` at random moments after its first result,
again and again: does every recording say how its flight ended? (forty-ninth session)

    python3 docs/experiments/sigterm_stress.py [--runs 8] [--seed 1]

One line a run: the delay, the exit code, each mission folder's outcome, the folders with no
readable info.json, and the run's last line on stderr."""
import argparse
import json
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def one_run(delay_s: float) -> str:
    rec = Path(tempfile.mkdtemp()) / "rec"
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "eval", "missions", "--n",
                             "6", "--jobs", "2", "--record", str(rec)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if line.startswith("[  1/6]"):
            break
    time.sleep(delay_s)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    outcomes, unreadable = {}, []
    for folder in sorted(rec.iterdir()):
        try:
            outcomes[folder.name] = json.loads((folder / "info.json").read_text()).get("outcome")
        except (OSError, ValueError):
            unreadable.append(folder.name)
    last = err.strip().splitlines()[-1:] or [""]
    return f"{delay_s:.3f} s  rc {proc.returncode}  {outcomes}  unreadable {unreadable}  {last[0]}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    for i in range(args.runs):
        print(i, one_run(rng.choice([0, 0.001, 0.005, 0.02, 0.05, 0.1, 0.3])), flush=True)


if __name__ == "__main__":
    main()
