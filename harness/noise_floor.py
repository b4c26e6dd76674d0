"""The optimizer's own noise floor: how much a final cost moves when the start trajectory barely does.

A leaderboard ranks methods by differences of final costs; a difference smaller than what the
optimizer itself changes under a negligible perturbation of its initial trajectory is noise, not a
better choice of goal. So every run re-solves a seeded sample of (situation, goal) pairs of the
experience from its straight line plus a small smooth bump, and reports the relative change of the
final cost, |U' - U| / U in percent: median, 90th percentile and the largest, in
``leaderboard.json`` → ``dataset.noise_floor_pct`` (and leaderboard.md, the report).

The bump: every interior waypoint ξ[t] moves by δ sin(π τ_t) u, τ_t = t / (T - 1), with u a unit
vector in joint space drawn per pair and δ = ``amplitude`` (default 0.05 rad, about 3°, small against
the 1-2 rad the joints travel between start and goal), so the endpoints stay
and the bump is as smooth as the prior likes. Pairs are drawn without replacement from every
collision-free run of the experience with ``SeedSequence([seed, 0x4E4F495345])``; the re-runs go
through the same store and executor as the experience, so they are cached like any run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

DEFAULT_PAIRS = 60
DEFAULT_AMPLITUDE = 0.05
_STREAM = 0x4E4F495345  # "NOISE": keeps this draw apart from every other use of the suite's seed


def perturbed_line(start, goal, n_waypoints: int, amplitude: float, rng: np.random.Generator) -> np.ndarray:
    """The straight line from ``start`` to ``goal`` (``n_waypoints`` rows) plus δ sin(πτ) u."""
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    tau = np.linspace(0.0, 1.0, int(n_waypoints))[:, None]
    u = rng.normal(size=start.shape)
    u /= np.linalg.norm(u)
    return start + tau * (goal - start) + amplitude * np.sin(np.pi * tau) * u


@dataclass(frozen=True)
class NoisePair:
    situation: Any          # harness.world.situations.Situation
    goal: Any               # harness.world.goalset.Goal
    cost: float             # the experience's final cost from the straight line
    init: np.ndarray        # the bumped straight line to re-solve from


def sample_pairs(runs: pd.DataFrame, worlds: dict, n_waypoints: int, n_pairs: int = DEFAULT_PAIRS,
                 amplitude: float = DEFAULT_AMPLITUDE, seed: int = 0) -> list[NoisePair]:
    """Seeded pairs to re-solve: usable runs (:func:`harness.evaluation.usable_runs`, cost > 0), each
    with its perturbed initial trajectory (see the module docstring)."""
    from harness.evaluation import usable_runs

    by_id = {w.situation.situation_id: w for ws in worlds.values() for w in ws}
    ok = runs[usable_runs(runs) & (runs["cost"].to_numpy(dtype=float) > 0)]
    ok = ok.sort_values(["situation_id", "yaw_index"]).reset_index(drop=True)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _STREAM]))
    picks = rng.choice(len(ok), size=min(int(n_pairs), len(ok)), replace=False) if len(ok) else []
    pairs = []
    for i in sorted(int(p) for p in picks):
        row = ok.iloc[i]
        w = by_id[str(row["situation_id"])]
        goal = next(g for g in w.goal_set.goals if g.yaw_index == int(row["yaw_index"]))
        init = perturbed_line(w.situation.start, goal.q, n_waypoints, amplitude, rng)
        pairs.append(NoisePair(w.situation, goal, float(row["cost"]), init))
    return pairs


def summarize(original: np.ndarray, perturbed: np.ndarray, amplitude: float) -> dict:
    """``{"median", "p90", "max", "n", "amplitude_rad"}`` of 100 |U' - U| / U over the pairs whose
    re-run finished (a failed re-run is counted in ``failed``, not as a number)."""
    original, perturbed = np.asarray(original, dtype=float), np.asarray(perturbed, dtype=float)
    good = np.isfinite(perturbed)
    rel = 100.0 * np.abs(perturbed[good] - original[good]) / original[good]
    out = {"n": int(good.sum()), "failed": int((~good).sum()), "amplitude_rad": float(amplitude)}
    if rel.size:
        out.update(median=round(float(np.median(rel)), 4), p90=round(float(np.percentile(rel, 90)), 4),
                   max=round(float(rel.max()), 4))
    else:
        out.update(median=None, p90=None, max=None)
    return out


def measure_noise_floor(runs: pd.DataFrame, worlds: dict, suite, opt_params: dict, plugins, store, executor,
                        n_waypoints: int, n_pairs: int = DEFAULT_PAIRS, amplitude: float = DEFAULT_AMPLITUDE,
                        seed: int = 0) -> dict:
    """Re-solve the sampled pairs (through ``store`` and ``executor``) and summarise the change."""
    from harness.api import FAILED_STATUSES
    from harness.experience import build_experience, make_spec, optimizer_identity

    pairs = sample_pairs(runs, worlds, n_waypoints, n_pairs, amplitude, seed)
    if not pairs:
        return summarize(np.zeros(0), np.zeros(0), amplitude)
    grasp_height = suite.task.goal_set.grasp_height
    identity = optimizer_identity(plugins, suite.optimizer.plugin, opt_params)
    specs = [make_spec(p.situation, p.goal, grasp_height, suite.optimizer.plugin, opt_params, plugins, init=p.init,
                       identity=identity) for p in pairs]
    rows, _ = build_experience(specs, store, executor, progress=False, timeout_s=suite.execution.timeout_s,
                               retries=suite.execution.retries)
    by_key = rows.set_index("run_key")
    perturbed = []
    for spec in specs:
        r = by_key.loc[spec.key]
        failed = str(r["status"]) in FAILED_STATUSES or not np.isfinite(float(r["cost"]))
        perturbed.append(np.nan if failed else float(r["cost"]))
    return summarize(np.array([p.cost for p in pairs]), np.array(perturbed), amplitude)
