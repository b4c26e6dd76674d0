"""A driver process for fault tests: builds a fake-optimizer experience like ``harness run`` does.

    python drive_experience.py CACHE OUT.csv [--executor process] [--workers 2] [--situations 4]
                               [--goals 8] [--delay 0.0] [--fault NAME --fraction F]

Exits 130 on KeyboardInterrupt (as the CLI does) and 3 when some runs failed. Needs the fake
plugin distribution on PYTHONPATH (see fake_env.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("cache")
    ap.add_argument("out")
    ap.add_argument("--executor", default="process")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--situations", type=int, default=4)
    ap.add_argument("--goals", type=int, default=8)
    ap.add_argument("--delay", type=float, default=0.0)
    ap.add_argument("--fault", default=None)
    ap.add_argument("--fraction", type=float, default=0.0)
    args = ap.parse_args()

    import workload

    from harness.executors import make_executor
    from harness.experience import build_experience
    from harness.plugins import get_plugin_manager
    from harness.store import Store

    params = {"delay_s": args.delay}
    if args.fault:
        params.update(fault=args.fault, fault_fraction=args.fraction)
    specs = workload.specs(get_plugin_manager(), args.situations, args.goals, **params)
    store = Store.open(args.cache)
    try:
        with make_executor(args.executor, workers=args.workers) as ex:
            table, summary = build_experience(specs, store, ex)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        store.close()
    table.to_csv(args.out, index=False)
    print(f"computed={summary.optimizer_runs} cached={summary.cached_runs}", file=sys.stderr)
    return 3 if summary.failures else 0


if __name__ == "__main__":
    sys.exit(main())
