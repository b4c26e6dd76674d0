"""Domain adaptation (paper §3.1.2) and standardisation with training statistics only."""

import numpy as np
import pandas as pd
import pytest

from harness.errors import BadInputError
from harness.features import domain_adapt

COLUMNS = ["start_goal_distance", "goal_obstacle_cost", "straight_line_obstacle_cost", "goal_radius"]


def _situation(sid, split, distance, line_cost, goal_cost=None, radius=None):
    n = len(distance)
    return pd.DataFrame({
        "situation_id": [sid] * n,
        "split": [split] * n,
        "yaw_index": np.arange(n),
        "yaw": np.linspace(0, 2 * np.pi, n, endpoint=False),
        "start_goal_distance": np.asarray(distance, float),
        "goal_obstacle_cost": np.asarray(goal_cost if goal_cost is not None else np.arange(n) * 0.1, float),
        "straight_line_obstacle_cost": np.asarray(line_cost, float),
        "goal_radius": np.asarray(radius if radius is not None else np.arange(n) % 3, float),
        "desc_0": np.full(n, float(len(sid))),
    })


def _table(test_scale=1.0):
    rng = np.random.default_rng(0)
    parts = []
    for i in range(4):
        parts.append(_situation(f"train/{i}", "train", rng.uniform(1, 3, 5), rng.uniform(0, 2, 5)))
    for i in range(3):
        parts.append(_situation(f"test/{i}", "test", test_scale * rng.uniform(1, 3, 5),
                                test_scale * rng.uniform(0, 2, 5)))
    return pd.concat(parts, ignore_index=True)


def test_scaled_situations_are_identical_in_normalised_columns():
    base = _situation("train/0", "train", [1.0, 2.0, 4.0], [0.5, 0.0, 1.5])
    scaled = _situation("train/1", "train", [10.0, 20.0, 40.0], [5.0, 0.0, 15.0])
    out, learner = domain_adapt(pd.concat([base, scaled], ignore_index=True), COLUMNS, "train")
    a, b = out[out.situation_id == "train/0"], out[out.situation_id == "train/1"]
    for c in ("start_goal_distance", "straight_line_obstacle_cost"):
        np.testing.assert_allclose(a[c].to_numpy(), b[c].to_numpy(), rtol=0, atol=1e-12)
        # the scene's difficulty survives in the appended situation means
        assert a[f"situation_mean_{c}"].nunique() == 1
        assert b[f"situation_mean_{c}"].iloc[0] > a[f"situation_mean_{c}"].iloc[0]
    assert learner == COLUMNS + ["situation_mean_start_goal_distance",
                                 "situation_mean_straight_line_obstacle_cost"]


def test_normalisation_divides_by_the_situation_mean_before_standardising():
    frame = _situation("train/0", "train", [1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    out, _ = domain_adapt(frame, COLUMNS, "train", standardise=False)
    np.testing.assert_allclose(out["start_goal_distance"], [0.5, 1.0, 1.5])
    # a situation whose straight lines are all free has mean 0: every goal is "as costly as the mean"
    np.testing.assert_allclose(out["straight_line_obstacle_cost"], [1.0, 1.0, 1.0])
    np.testing.assert_allclose(out["situation_mean_start_goal_distance"], 2.0)
    np.testing.assert_allclose(out["raw_start_goal_distance"], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(out["raw_situation_mean_start_goal_distance"], 2.0)
    # columns that are not normalised pass through unchanged
    np.testing.assert_allclose(out["goal_radius"], frame["goal_radius"])


@pytest.mark.parametrize("enabled", [True, False])
def test_standardisation_uses_training_rows_only(enabled):
    table = _table()
    out, learner = domain_adapt(table, COLUMNS, "train", enabled=enabled)
    train = out.split == "train"
    for c in learner:
        assert abs(out.loc[train, c].mean()) < 1e-12
        assert out.loc[train, c].std(ddof=0) == pytest.approx(1.0)
        mu, sd = out.attrs["standardisation"][c]
        normalised = enabled and c in ("start_goal_distance", "straight_line_obstacle_cost")
        if not normalised:  # test rows are mapped with the training mean and std
            np.testing.assert_allclose(out.loc[~train, c], (out.loc[~train, f"raw_{c}"] - mu) / sd)


def test_no_test_split_leakage():
    """Changing every test row changes no training row, and test rows use the training mean/std."""
    one, learner = domain_adapt(_table(test_scale=1.0), COLUMNS, "train")
    two, _ = domain_adapt(_table(test_scale=50.0), COLUMNS, "train")
    train = one.split == "train"
    pd.testing.assert_frame_equal(one.loc[train, learner], two.loc[train, learner])
    assert one.attrs["standardisation"] == two.attrs["standardisation"]
    # recompute the test rows by hand from the raw values and the training statistics
    raw = _table(test_scale=50.0)
    test = raw.split == "test"
    stats = two.attrs["standardisation"]
    sgd = raw.loc[test, "start_goal_distance"]
    sgd_mean = sgd.groupby(raw.loc[test, "situation_id"]).transform("mean")
    mu, sd = stats["start_goal_distance"]
    np.testing.assert_allclose(two.loc[test, "start_goal_distance"], (sgd / sgd_mean - mu) / sd)
    mu, sd = stats["situation_mean_start_goal_distance"]
    np.testing.assert_allclose(two.loc[test, "situation_mean_start_goal_distance"], (sgd_mean - mu) / sd)
    mu, sd = stats["goal_radius"]
    np.testing.assert_allclose(two.loc[test, "goal_radius"], (raw.loc[test, "goal_radius"] - mu) / sd)
    # the training statistics are those of the training rows alone
    train_raw = raw[raw.split == "train"]
    assert stats["goal_radius"][0] == pytest.approx(train_raw["goal_radius"].mean())
    assert stats["goal_radius"][1] == pytest.approx(train_raw["goal_radius"].std(ddof=0))


def test_several_training_splits_and_constant_column():
    table = _table()
    table["goal_radius"] = 2.0
    out, _ = domain_adapt(table, COLUMNS, ["train", "test"])
    assert out.attrs["standardisation"]["goal_radius"] == (2.0, 1.0)  # constant: only centred
    np.testing.assert_allclose(out["goal_radius"], 0.0)


def test_input_frame_is_not_modified():
    table = _table()
    before = table.copy()
    domain_adapt(table, COLUMNS, "train")
    pd.testing.assert_frame_equal(table, before)


def test_missing_column_lists_available_columns():
    with pytest.raises(BadInputError) as err:
        domain_adapt(_table(), ["start_goal_distance", "elbow_rooom"], "train")
    msg = str(err.value)
    assert "'elbow_rooom'" in msg and "goal_obstacle_cost" in msg and "straight_line_obstacle_cost" in msg


def test_missing_training_split_and_nan_are_errors():
    with pytest.raises(BadInputError, match="no rows of the training split validation"):
        domain_adapt(_table(), COLUMNS, "validation")
    table = _table()
    table.loc[7, "goal_radius"] = np.nan
    with pytest.raises(BadInputError, match=r"'goal_radius'.*train/1"):
        domain_adapt(table, COLUMNS, "train")


def test_adapting_twice_is_refused():
    out, _ = domain_adapt(_table(), COLUMNS, "train")
    with pytest.raises(BadInputError, match="already adapted"):
        domain_adapt(out, COLUMNS, "train")


def test_standardisation_travels_with_columns_uncopied():
    """The statistics are read-only and shared, not deep-copied, by every frame and column taken
    from the adapted table (pandas copies ``attrs`` on each; a dict cost ~17 µs per column)."""
    import copy
    import pickle

    out, learner = domain_adapt(_table(), COLUMNS, "train")
    stats = out.attrs["standardisation"]
    assert set(stats) == set(learner)
    assert out[learner[0]].attrs["standardisation"] is stats
    assert out[out.split == "test"].attrs["standardisation"] is stats
    assert copy.deepcopy(stats) is stats
    with pytest.raises(TypeError):
        stats[learner[0]] = (0.0, 1.0)
    again = pickle.loads(pickle.dumps(out))
    assert again.attrs["standardisation"] == stats
    assert dict(again.attrs["standardisation"]) == dict(stats)
