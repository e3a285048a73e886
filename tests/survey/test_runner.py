"""The settings fingerprint: what decides a run's result, and nothing else."""

from bathyplan.config import RunConfig
from bathyplan.registry import unread_sections
from bathyplan.survey.runner import settings_fingerprint


def _fingerprints(planner: str, config: RunConfig) -> tuple[str, str, str, str]:
    base = settings_fingerprint("synthetic", planner, config)
    bo = settings_fingerprint("synthetic", planner, config.replace("bo", mean_term="signed"))
    lines = settings_fingerprint("synthetic", planner, config.replace("lawnmower", overlap=0.3))
    shared = settings_fingerprint("synthetic", planner, config.replace("map", num_inducing=99))
    return base, bo, lines, shared


def test_a_lawnmower_run_keeps_its_fingerprint_when_only_the_bo_settings_change():
    base, bo, lines, shared = _fingerprints("lawnmower", RunConfig())
    assert bo == base
    assert lines != base and shared != base
    assert unread_sections("lawnmower") == ("bo",)


def test_a_bo_run_keeps_its_fingerprint_when_only_the_lawnmower_settings_change():
    base, bo, lines, shared = _fingerprints("nonmyopic", RunConfig())
    assert lines == base
    assert bo != base and shared != base
    assert unread_sections("myopic") == ("lawnmower",)


def test_the_budget_and_seed_count_for_every_planner():
    config = RunConfig()
    for planner in ("lawnmower", "adaptive", "myopic", "nonmyopic"):
        base = settings_fingerprint("synthetic", planner, config)
        assert settings_fingerprint("synthetic", planner,
                                    config.replace("survey", budget=123.0)) != base
        assert settings_fingerprint("synthetic", planner,
                                    config.replace("survey", seed=7)) != base
