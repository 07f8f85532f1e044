"""``groundstation eval compare A B``: two `eval missions` runs of the same missions, side by
side, mission by mission.

Two versions of the flight over 100 missions at a few collisions each differ by two or three
from chance alone: any change moves every later meeting with a walker (who keeps their own
clock), so a mission the change never touches as a rule still flies another way. Paired, the
missions both fly to the bit alike say nothing, and the verdict rests on the ones that differ:
which the second run fixed, which it broke, and how likely so lopsided a split of them is by
chance (an exact two-sided sign test). Without walkers (``eval missions --no-walkers``) only
the change moves a flight, and the pairs are as clean as they get.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import UsageError

_SAME_MISSION = ("map", "start", "goal", "world_seed", "obstacles", "people", "limit_s",
                 "map_people")


def load_run(path: str | Path) -> dict[int, dict]:
    """The rows of a run's missions.jsonl (``path``: the run's --out folder or the file),
    keyed by mission index. A run stopped part way has the missions it flew; a line cut
    short by the stop is left out."""
    p = Path(path)
    f = p / "missions.jsonl" if p.is_dir() else p
    if not f.is_file():
        raise UsageError(f"{path}: no missions.jsonl there; give the --out folder of an "
                         "`eval missions` run")
    rows = {}
    for line in f.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if not isinstance(row, dict) or "mission" not in row:
            raise UsageError(f"{f}: not an `eval missions` log (a line without a mission)")
        rows[row["mission"]["index"]] = row
    return rows


def _same_flight(a: dict, b: dict) -> bool:
    keys = ("cause", "flight_s", "path_m", "miss_m")
    return all(a[k] == b[k] for k in keys)


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact p-value of a split at least this lopsided among wins + losses
    discordant pairs, were either run as likely to win each."""
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(wins, losses) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def compare(a: dict[int, dict], b: dict[int, dict]) -> dict:
    """The paired verdict over the missions both runs flew (1-based numbers, as the runs'
    progress lines count)."""
    common = sorted(set(a) & set(b))
    if not common:
        raise UsageError("the two runs share no mission; compare runs of the same --maps "
                         "and --seed")
    for i in common:
        ma, mb = a[i]["mission"], b[i]["mission"]
        if any(ma.get(k) != mb.get(k) for k in _SAME_MISSION):
            raise UsageError(f"mission {i + 1} is not the same mission in both runs; compare "
                             "runs of the same --maps, --seed and --no-walkers")
    fixed = [i + 1 for i in common if not a[i]["success"] and b[i]["success"]]
    broken = [i + 1 for i in common if a[i]["success"] and not b[i]["success"]]
    both = [i + 1 for i in common if not a[i]["success"] and not b[i]["success"]]
    same = [i + 1 for i in common if _same_flight(a[i], b[i])]

    def side(rows):
        return {"successes": sum(rows[i]["success"] for i in common),
                "collisions": sum(rows[i]["collision"] for i in common),
                "failures": {i + 1: rows[i]["cause"] for i in common if not rows[i]["success"]}}
    return {"missions": len(common), "same_flight": len(same),
            "changed": [i + 1 for i in common if i + 1 not in same],
            "a": side(a), "b": side(b), "fixed": fixed, "broken": broken,
            "both_failed": both, "p_value": round(sign_test(len(fixed), len(broken)), 4)}


def report(result: dict, name_a: str, name_b: str, print_=print) -> None:
    n = result["missions"]
    for key, name in (("a", name_a), ("b", name_b)):
        s = result[key]
        print_(f"{key.upper()} {name}: {s['successes']}/{n} succeeded, "
               f"{s['collisions']} collisions")
    print_(f"paired over the {n} missions both flew: {result['same_flight']} flown alike, "
           f"{len(result['changed'])} differently")
    for label, key, which in (("fixed by B", "fixed", "a"), ("broken by B", "broken", "b"),
                              ("failed in both", "both_failed", "b")):
        causes = result[which]["failures"]
        items = "; ".join(f"{i}: {causes[i]}" for i in result[key]) or "none"
        print_(f"  {label} ({len(result[key])}): {items}")
    print_(f"sign test on the {len(result['fixed']) + len(result['broken'])} missions that "
           f"only one run failed: p = {result['p_value']:.3f} "
           f"({'a difference' if result['p_value'] < 0.05 else 'no difference'} at 5 %)")
