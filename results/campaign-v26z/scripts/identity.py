"""Is each run of a campaign folder the same run as the same seed's in a reference campaign?

    python results/campaign-v26z/scripts/identity.py RUNS REFERENCE

A run is the same where its metrics.csv is equal byte for byte and its plans.jsonl equal
plan by plan less each plan's "timing" (the project's rule for a reproduced run, as in
tests/planners/test_bo.py and examples/replay_run.py). Prints one line per run and a count.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _plans(run: Path) -> list[dict]:
    lines = (run / "plans.jsonl").read_text().splitlines()
    return [{k: v for k, v in json.loads(line).items() if k != "timing"} for line in lines]


def main() -> int:
    runs, reference = Path(sys.argv[1]), Path(sys.argv[2])
    same = total = 0
    for summary in sorted(runs.glob("*/*/seed*/summary.json")):
        run = summary.parent
        if run.parent.is_symlink() or run.parent.parent.is_symlink():
            continue  # linked lawn-mowers are the reference's own
        other = reference / run.relative_to(runs)
        total += 1
        if not (other / "metrics.csv").is_file():
            print(f"{run.relative_to(runs)}: no run in {reference}")
            continue
        metrics = (run / "metrics.csv").read_bytes() == (other / "metrics.csv").read_bytes()
        mine, theirs = _plans(run), _plans(other)
        plans = mine == theirs
        differ = next((i for i, (a, b) in enumerate(zip(mine, theirs)) if a != b), None)
        same += metrics and plans
        print(f"{run.relative_to(runs)}: metrics.csv {'equal' if metrics else 'DIFFERENT'}, "
              f"{len(mine)} plans {'equal' if plans else f'DIFFERENT (first at {differ})'}")
    print(f"{same} of {total} runs the same as {reference}'s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
