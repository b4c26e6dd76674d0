"""The drawn situations do not move when the sampler's collision checks get cheaper: 240 draws of
fig9_main's and smoke's splits (30 situations each, first draws and redraws) hash to what they
were at a75919c, before the checker shared its robot tables and the scene arrays (issue 19). The
start is the first perturbed nominal configuration the checker clears, so a changed verdict
changes the hash. A change that is meant to move situations updates this pin (and the cache keys
that depend on them, harness.worlds)."""

import hashlib

from harness.suite import load_suite
from harness.world.robot import load_robot
from harness.world.situations import sample_situation
from tests.helpers import REPO

PINNED = "b5e38abe5fc34e70561db56cb5076b4add85aa4c6a13fd7d31d1bc1babafda23"


def test_situations_are_those_of_a75919c():
    robot = load_robot("panda")
    h = hashlib.sha256()
    for name in ("fig9_main", "smoke"):
        suite = load_suite(REPO / "scenarios" / f"{name}.yaml")
        for split, spec in sorted(suite.splits.items()):
            for i in range(30):
                for attempt in (0, 1):
                    h.update(sample_situation(split, spec, robot, i, attempt=attempt).canonical_json().encode())
    assert h.hexdigest() == PINNED
