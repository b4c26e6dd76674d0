"""Run keys: content addresses stable across processes and key order, changed by anything that matters."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from harness import experience
from harness.experience import run_key

BASE = {"situation_key": "ab" * 32, "goal_q": [0.1, -0.2, 0.3], "yaw_index": 2, "optimizer": "goalset_chomp",
        "optimizer_version": "3", "params": {"n_waypoints": 64, "step": 0.1, "weights": {"a": 1.0, "b": 2}},
        "init": None}


def key(**changes):
    kw = {**BASE, **changes}
    return run_key(kw.pop("situation_key"), kw.pop("goal_q"), kw.pop("yaw_index"), kw.pop("optimizer"),
                   kw.pop("optimizer_version"), kw.pop("params"), kw.pop("init"), **kw)


def test_key_is_sha256_hex_and_the_same_in_another_process():
    k = key()
    assert len(k) == 64 and int(k, 16) >= 0
    code = ("from harness.experience import run_key; print(run_key('ab'*32, [0.1, -0.2, 0.3], 2, 'goalset_chomp', "
            "'3', {'weights': {'b': 2, 'a': 1.0}, 'step': 0.1, 'n_waypoints': 64}, None))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONHASHSEED": "12345"})
    assert out.stdout.strip() == k


def test_key_ignores_key_order_float_noise_and_container_types():
    a = yaml.safe_load("n_waypoints: 64\nstep: 0.1\nweights: {a: 1.0, b: 2}\n")
    b = yaml.safe_load("weights: {b: 2, a: 1.0}\nstep: 0.1\nn_waypoints: 64\n")
    assert key(params=a) == key(params=b) == key()
    assert key(goal_q=(0.1, -0.2, 0.30000000000000004)) == key()
    assert key(goal_q=np.array([0.1, -0.2, 0.3])) == key()
    assert key(goal_q=[0.1, -0.0, 0.3]) == key(goal_q=[0.1, 0.0, 0.3])


@pytest.mark.parametrize("change", [
    {"situation_key": "cd" * 32}, {"goal_q": [0.1, -0.2, 0.31]}, {"yaw_index": 3}, {"optimizer": "chomp"},
    {"optimizer_version": "4"}, {"params": {**BASE["params"], "step": 0.2}},
    {"params": {**BASE["params"], "extra": True}}, {"params": {**BASE["params"], "n_waypoints": 65}},
    {"init": np.zeros((4, 3))}, {"grasp_height": 0.05},
])
def test_any_parameter_or_version_change_changes_the_key(change):
    assert key(**change) != key()


def test_store_schema_is_part_of_the_key(monkeypatch):
    before = key()
    monkeypatch.setattr(experience, "STORE_SCHEMA", experience.STORE_SCHEMA + 1)
    assert key() != before


def test_values_without_a_canonical_form_are_refused():
    with pytest.raises(TypeError, match="cache key"):
        key(params={"callback": print})
