"""Time this checkout against an older commit, alternately, on this machine.

    python tools/against_baseline.py                        # fig9_main against 35d40fd, 2 rounds
    python tools/against_baseline.py --suite quickstart --rounds 3
    python tools/against_baseline.py --bench benchmarks/test_optimizer_speed.py::test_goalset_chomp_run

A shared VM's speed drifts by tens of percent within an hour, so an absolute target ("fig9_main in
60 s", "a run in 6 ms") measured on another machine is only comparable through a reference timed
beside it: issue 19's targets were set with 35d40fd measured at 50 s (its own fig9_main) and
11.0 ms (one run), so the current code's ratio to 35d40fd, timed here alternately, says what it
would take there (README, Performance). The older commit is checked out as a git worktree in a
temporary directory (with its own numba cache, compiled by one unrecorded warm-up round) and run
from source through ``PYTHONPATH``, as this checkout is; each tree runs its own suite file or
benchmark, each suite run from an empty experience cache. Printed per run: wall time, CPU time
(user + system, the run's processes together) and peak RSS (its largest process); then each
round's ratio and their median.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# issue 19's baseline: the tree its figures (50 s fig9_main, 11.0 ms a run) were measured on
DEFAULT_REV = "35d40fd"


def worktree(rev: str, where: Path) -> Path:
    """``rev`` checked out at ``where`` (detached), importable as harness + harness_plugins."""
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "--force", str(where), rev],
                   check=True, capture_output=True, text=True)
    # the project installs plugins/ as harness_plugins (pyproject's package-dir); from source, a link
    (where / "harness_plugins").symlink_to(where / "plugins", target_is_directory=True)
    return where


def timed(cmd: list[str], tree: Path, cwd: Path) -> dict:
    """Run ``cmd`` with ``tree`` first on the import path: wall s, CPU s and peak RSS MB (a
    failing command ends the tool with its exit code and the tail of its stderr)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    env.pop("HARNESS_CACHE", None)
    with tempfile.TemporaryFile("w+") as err:  # a file, not a pipe: a chatty run never blocks on it
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=err, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            err.seek(0)
            raise SystemExit(f"{' '.join(cmd)} (in {tree}) failed with exit code {code}:\n{err.read()[-2000:]}")
    # a child's rusage covers the processes it waited for; ru_maxrss is the largest one's, in KiB
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "rss_mb": usage.ru_maxrss / 1024}


def suite_run(tree: Path, suite: str, scratch: Path) -> dict:
    run = Path(tempfile.mkdtemp(dir=scratch))
    return timed([sys.executable, "-m", "harness", "run", str(tree / "scenarios" / f"{suite}.yaml"),
                  "--out", str(run / "out"), "--cache", str(run / "cache")], tree, scratch)


def bench_run(tree: Path, node: str, scratch: Path) -> dict:
    report = Path(tempfile.mkdtemp(dir=scratch)) / "bench.json"
    got = timed([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", node, "--benchmark-only", "-q",
                 f"--benchmark-json={report}"], tree, tree)
    benchmarks = json.loads(report.read_text())["benchmarks"]
    if len(benchmarks) != 1:
        raise SystemExit(f"{node} ran {len(benchmarks)} benchmarks in {tree}; name exactly one")
    return {**got, "median_ms": 1e3 * benchmarks[0]["stats"]["median"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rev", default=DEFAULT_REV, help=f"the older commit (default {DEFAULT_REV})")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--suite", default="fig9_main", help="a scenarios/ suite of both trees (default fig9_main)")
    what.add_argument("--bench", help="one benchmark node id, e.g. benchmarks/test_optimizer_speed.py::test_goalset_chomp_run")
    parser.add_argument("--rounds", type=int, default=2, help="alternations, after a warm-up round (default 2)")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="against-baseline-") as tmp:
        scratch = Path(tmp)
        old = worktree(args.rev, scratch / "baseline")
        try:
            trees = {args.rev: old, "this checkout": REPO}
            measure = ((lambda tree: bench_run(tree, args.bench, scratch)) if args.bench
                       else (lambda tree: suite_run(tree, args.suite, scratch)))
            key = "median_ms" if args.bench else "wall_s"
            print(f"{args.bench or args.suite}: {args.rev} against this checkout, {args.rounds} rounds")
            for tree in trees.values():  # both numba caches compiled, both trees' imports warm
                measure(tree)
            ratios = []
            for r in range(args.rounds):
                got = {}
                for name, tree in trees.items():
                    got[name] = m = measure(tree)
                    extra = f"  {m['median_ms']:.2f} ms median" if args.bench else ""
                    print(f"  round {r + 1}  {name:>14}  {m['wall_s']:7.2f} s wall  {m['cpu_s']:7.1f} s CPU"
                          f"  {m['rss_mb']:6.0f} MB{extra}", flush=True)
                ratios.append(got["this checkout"][key] / got[args.rev][key])
                print(f"  round {r + 1}  this checkout / {args.rev}: {ratios[-1]:.3f}")
            print(f"median ratio ({key}): {statistics.median(ratios):.3f}")
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(old)],
                           check=False, capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
