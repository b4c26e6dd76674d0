"""The report's pictures drawn in a child process (harness/offload.py): the same pixels as in the
driver, and pybullet never loaded in the driver."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

from tests.conftest import REPO

_DRAW = """
    import json, sys
    import numpy as np
    from harness.offload import render_picture, render_process
    from harness.report.pictures import Picture
    from harness.suite import SplitSpec
    from harness.world.robot import load_robot
    from harness.world.situations import sample_situations

    robot = load_robot("panda")
    situation = next(iter(sample_situations("test", SplitSpec(count=1, seed=5), robot)))
    q = np.asarray(situation.start, dtype=float)
    pic = Picture("two robots", [(q, None), (q + 0.2, (0.9, 0.2, 0.2, 1.0))], [("start", None)])
    {how}
    print(json.dumps({{"pybullet": "pybullet" in sys.modules, "sum": int(rgb.astype(np.int64).sum()),
                      "shape": list(rgb.shape)}}))
"""


def _draw(how: str) -> dict:
    code = textwrap.dedent(_DRAW.format(how=how))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_picture_drawn_in_the_child_process_is_the_one_drawn_in_the_driver():
    child = _draw("with render_process():\n        rgb = render_picture(pic, situation, robot, 240, 180)")
    here = _draw("rgb = render_picture(pic, situation, robot, 240, 180)")
    assert child["pybullet"] is False and here["pybullet"] is True
    assert child["shape"] == here["shape"] == [180, 240, 3] and child["sum"] == here["sum"]
