from bathyplan.config import RunConfig, is_run_record


def _record() -> dict:
    data = RunConfig().to_dict()
    data["scenario"] = {"name": "synthetic", "source": "synthetic"}
    data["planner"] = {"name": "lawnmower"}
    return data


def test_a_run_record_sets_every_setting_and_a_users_file_is_not_one():
    record = _record()
    assert is_run_record(record) and RunConfig.settings_left_out(record) == []
    assert not is_run_record({"bo": {"q": 3}, "planner": {"name": "nonmyopic"}})
    assert not is_run_record({})


def test_the_settings_a_record_leaves_out_are_named():
    record = _record()
    del record["bo"]["opening"]
    del record["map"]["training_loss"]
    record.pop("metrics")
    left_out = RunConfig.settings_left_out(record)
    assert "bo.opening" in left_out and "map.training_loss" in left_out
    assert {key for key in left_out if key.startswith("metrics.")} == {
        f"metrics.{key}" for key in RunConfig().to_dict()["metrics"]}
    assert "bo.q" not in left_out
    # Settings with no value by default (a navigation profile's) are never recorded.
    assert not any(key.startswith("navigation.") for key in left_out)
