"""``situations.json``: a run's situations with their goal sets, as plain JSON (issue 18 item 2).

A run directory carries it so that its situations can be handed to other tools
(``harness export robometrics RUN_DIR``) without re-sampling the suite or re-solving IK, and
``harness import robometrics FILE`` writes the same format. Layout::

    {"format": "goalset-harness situations", "version": 1, "robot": "panda",
     "yaw_samples": 16, "grasp_height": 0.0,
     "splits": {"test": [{"situation": Situation.to_dict(),
                          "goals": [{"yaw_index": 3, "yaw": 1.178, "q": [...]}, ...]}, ...]}}

Lengths in metres, angles in radians, the robot's base frame; ``goals`` are the kept goals of the
situation's goal set (``yaw_index`` ascending), each the IK solution of the grasp at that yaw.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from harness.errors import BadInputError

FORMAT = "goalset-harness situations"
VERSION = 1


@dataclass
class FixedSituation:
    """One situation and its goals as a file holds them."""

    situation: Any                       # harness.world.situations.Situation
    goals: list[tuple[int, float, np.ndarray]]  # (yaw_index, yaw, q)


def situations_payload(worlds_by_split: Mapping[str, Sequence[Any]], robot_name: str, yaw_samples: int,
                       grasp_height: float) -> dict:
    """The JSON document of this module for built worlds (``harness.worlds.World``)."""
    splits = {split: [FixedSituation(w.situation, [(g.yaw_index, g.yaw, g.q) for g in w.goal_set.goals])
                      for w in worlds] for split, worlds in worlds_by_split.items()}
    return payload_of(splits, robot_name, yaw_samples, grasp_height)


def payload_of(splits: Mapping[str, Sequence[FixedSituation]], robot_name: str, yaw_samples: int,
               grasp_height: float) -> dict:
    """The same document from :class:`FixedSituation` lists (what an import produces)."""
    return {
        "format": FORMAT, "version": VERSION, "robot": robot_name, "yaw_samples": int(yaw_samples),
        "grasp_height": float(grasp_height),
        "splits": {split: [{"situation": s.situation.to_dict(),
                            "goals": [{"yaw_index": int(k), "yaw": float(y), "q": [float(x) for x in q]}
                                      for k, y, q in s.goals]} for s in items]
                   for split, items in splits.items()},
    }


def read_situations(path: str | Path) -> tuple[dict, dict[str, list[FixedSituation]]]:
    """``(header, {split: [FixedSituation]})`` of a situations file; a clear error names the file
    and the entry that is wrong."""
    from harness.world.situations import Situation

    path = Path(path)
    try:
        doc = json.loads(path.read_text("utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise BadInputError(f"{path}: cannot read a situations file: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise BadInputError(f"{path}: not a {FORMAT!r} file (its 'format' is {doc.get('format') if isinstance(doc, dict) else None!r})")
    if doc.get("version") != VERSION:
        raise BadInputError(f"{path}: situations file version {doc.get('version')!r}; this harness reads {VERSION}")
    out: dict[str, list[FixedSituation]] = {}
    for split, items in (doc.get("splits") or {}).items():
        out[split] = []
        for i, item in enumerate(items):
            try:
                situation = Situation.from_dict(item["situation"])
                goals = [(int(g["yaw_index"]), float(g["yaw"]), np.asarray(g["q"], dtype=float))
                         for g in item["goals"]]
            except (KeyError, TypeError, ValueError) as exc:
                raise BadInputError(f"{path}: splits.{split}[{i}]: {type(exc).__name__}: {exc}") from None
            out[split].append(FixedSituation(situation, goals))
    header = {k: v for k, v in doc.items() if k != "splits"}
    return header, out
