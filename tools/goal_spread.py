"""How much the goal matters in a run: per split (and replication) the median over situations of the
worst-to-best final-cost ratio of the usable goals, and random's expected loss over them.

Usable: a run from the straight line that did not fail (no failed status, `collision` included),
with a finite positive cost — the runs U_min is taken over (docs/design.md §9).

    python tools/goal_spread.py runs/fig9_main
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from harness.api import FAILED_STATUSES


def spread(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (replication, split): situations, mean usable goals, median max/min, E[random loss] %."""
    if "init" in runs.columns:
        runs = runs[runs["init"].astype(str) == "straight_line"]
    free = runs["collision_free"].astype(str).str.lower().isin(["true", "1"])
    cost = pd.to_numeric(runs["cost"], errors="coerce")
    ok = runs[free & ~runs["status"].astype(str).isin(list(FAILED_STATUSES)) & np.isfinite(cost) & (cost > 0)].copy()
    ok["cost"] = pd.to_numeric(ok["cost"])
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
