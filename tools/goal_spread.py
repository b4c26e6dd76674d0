"""How much the goal matters in a run: per split (and replication) the median over situations of the
worst-to-best final-cost ratio of the usable goals, and random's expected loss over them.

Usable: a run from the straight line that :func:`harness.evaluation.usable_runs` accepts (the runs
U_min is taken over, docs/design.md §9), with a positive cost.

    python tools/goal_spread.py runs/fig9_main
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from harness.evaluation import usable_runs


def spread(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (replication, split): situations, mean usable goals, median max/min, E[random loss] %."""
    if "init" in runs.columns:
        runs = runs[runs["init"].astype(str) == "straight_line"]
    runs = runs.assign(cost=pd.to_numeric(runs["cost"], errors="coerce"))
    ok = runs[usable_runs(runs) & (runs["cost"].to_numpy(dtype=float) > 0)]
    keys = (["replication"] if "replication" in ok.columns else []) + ["split"]
    rows = []
    for key, g in ok.groupby(keys):
        per = g.groupby("situation_id")["cost"]
        rows.append({
            **dict(zip(keys, key if isinstance(key, tuple) else (key,))),
            "situations": per.ngroups,
            "usable_goals_mean": round(float(per.size().mean()), 2),
            "median_max_over_min": round(float(per.agg(lambda c: c.max() / c.min()).median()), 3),
            "random_expected_loss_pct": round(float(per.agg(lambda c: (c / c.min() - 1).mean()).mean() * 100), 1),
        })
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a `harness run --out` directory (reads its runs.csv)")
    args = ap.parse_args(argv)
    path = args.run_dir / "runs.csv"
    if not path.exists():
        print(f"error: {path} not found", file=sys.stderr)
        return 2
    print(spread(pd.read_csv(path)).to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
