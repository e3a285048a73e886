"""A planner from outside the package: registered through the ``bathyplan.planners`` entry
points, used by ``bathyplan survey --planner NAME`` like a built-in one."""

import json
import math
import sys
import types
from importlib import metadata

import pytest

from bathyplan.cli.main import main
from bathyplan.errors import ConfigError
from bathyplan.planners import registry
from bathyplan.planners.base import Plan, PlanningContext
from bathyplan.world.vehicle import DubinsPath, Pose

FAST = ["--beams", "16", "--ping-rate", "2", "--no-progress", "--inducing", "16",
        "--steps-per-second", "0.5", "--metrics-interval", "100", "--stride", "8"]


class NorthwardPlanner:
    """Two 60 m legs due north, then done: the smallest planner a plug-in can hold."""

    name = "northward"
    needs_map = False

    def __init__(self, scenario, config):
        self.turning_radius = config.vehicle.turning_radius
        self.legs = 0

    def nominal_length(self, start: Pose) -> float:
        return 120.0

    def plan(self, context: PlanningContext) -> Plan | None:
        if self.legs == 2:
            return None
        self.legs += 1
        s = context.start
        end = Pose(s.x + 60.0 * math.cos(s.yaw), s.y + 60.0 * math.sin(s.yaw), s.yaw)
        return Plan(DubinsPath([s, end], self.turning_radius), {"planner": self.name})


@pytest.fixture
def plugin(monkeypatch):
    """An installed plug-in package, as its entry point makes it visible."""
    module = types.ModuleType("northward_plugin")
    module.NorthwardPlanner = NorthwardPlanner
    monkeypatch.setitem(sys.modules, "northward_plugin", module)
    entry = metadata.EntryPoint("northward", "northward_plugin:NorthwardPlanner",
                                registry.ENTRY_POINT_GROUP)
    real = metadata.entry_points

    def entry_points(**selection):
        if selection.get("group") == registry.ENTRY_POINT_GROUP:
            return metadata.EntryPoints([entry])
        return real(**selection)

    monkeypatch.setattr(registry.metadata, "entry_points", entry_points)


def test_a_plugin_planner_runs_a_survey_from_the_command_line(plugin, tmp_path):
    assert "northward" in registry.available_planners()
    assert not registry.needs_map("northward")
    out = tmp_path / "run"
    assert main(["survey", "--scenario", "synthetic", "--planner", "northward", *FAST,
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["planner"] == "northward"
    assert summary["distance_m"] == pytest.approx(120.0, abs=1.0)


def test_a_plugin_that_cannot_be_loaded_is_one_clear_error(monkeypatch):
    entry = metadata.EntryPoint("broken", "no_such_package:Planner", registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry.metadata, "entry_points",
                        lambda **selection: metadata.EntryPoints([entry]))
    with pytest.raises(ConfigError, match="cannot be loaded"):
        registry.available_planners()
