"""Shared fixtures: the real sh2007 grid (from the data cache) and small configurations."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

from bathyplan.config import RunConfig
from bathyplan.survey.settings import SurveyConfig
from bathyplan.world import datacache
from bathyplan.world.loaders import load_bag
from bathyplan.world.navigation import NavigationConfig
from bathyplan.world.sonar import SonarConfig


def pytest_configure(config):
    # Two pytest-xdist workers share two cores: one torch thread each avoids oversubscription.
    if os.environ.get("PYTEST_XDIST_WORKER"):
        torch.set_num_threads(1)


@pytest.fixture(scope="session")
def sh2007_path() -> Path:
    """sh2007.bag from the data cache ($BATHYPLAN_DATA; the Makefile points it at ../shared)."""
    return datacache.fetch(datacache.SH2007)


@pytest.fixture(scope="session")
def sh2007(sh2007_path):
    return load_bag(sh2007_path)


@pytest.fixture
def fast_config() -> RunConfig:
    """A light sonar (16 beams at 4 Hz) so that whole surveys take a second or two."""
    return RunConfig(sonar=SonarConfig(n_beams=16, ping_rate=4.0),
                     survey=SurveyConfig(seed=0, chunk_duration=30.0))


@pytest.fixture
def exact_config() -> RunConfig:
    """No drift and no range noise: beams fall exactly where the geometry says."""
    return RunConfig(navigation=NavigationConfig.none(),
                     sonar=SonarConfig(range_noise_std=0.0))
