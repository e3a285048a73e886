import math
import time

import numpy as np

from bathyplan.planners.tree import Expansion, TreeSearch
from bathyplan.world.vehicle import Pose


def _stub(rewards_by_depth):
    calls = {"expand": 0, "condition": 0}

    def expand(node):
        calls["expand"] += 1
        rewards = np.asarray(rewards_by_depth[node.depth]) + 0.01 * node.pose.x
        poses = [Pose(node.pose.x + 10 * (k + 1), node.pose.y + node.depth, 0.0)
                 for k in range(len(rewards))]
        return Expansion(poses, rewards, np.array([0.5] * len(rewards)))

    def condition(parent, child):
        calls["condition"] += 1
        return f"map of {child.pose}"

    return expand, condition, calls


def test_full_tree_respects_depth_and_branching_and_backs_up_the_maximum():
    expand, condition, calls = _stub({0: [1.0, 2.0, 0.5], 1: [0.1, 3.0, 0.2]})
    tree = TreeSearch(expand, condition, max_depth=2, exploration=12.0, gamma=0.9)
    result = tree.search(Pose(0, 0, 0), "root map", deadline=math.inf)
    assert result.complete and result.expansions == 4 and result.nodes == 1 + 3 + 9
    assert calls["condition"] == 3  # one map per expanded node, none per candidate
    root = result.best.parent
    assert len(root.children) == 3
    for child in root.children:
        assert len(child.children) == 3
        assert all(len(g.children) == 0 and g.depth == 2 for g in child.children)
        assert child.value == max(g.reward + 0.9 * g.value for g in child.children)
    assert root.value == max(c.reward + 0.9 * c.value for c in root.children)
    assert result.best.backed_up(0.9) == root.value


def test_a_deadline_in_the_past_expands_nothing():
    expand, condition, calls = _stub({0: [1.0, 2.0, 0.5]})
    result = TreeSearch(expand, condition).search(Pose(0, 0, 0), "m", time.perf_counter() - 1)
    assert result.best is None and result.expansions == 0 and calls["expand"] == 0


def test_depth_one_tree_is_complete_after_the_root():
    expand, condition, calls = _stub({0: [1.0, 2.0, 0.5]})
    result = TreeSearch(expand, condition, max_depth=1).search(Pose(0, 0, 0), "m", math.inf)
    assert result.complete and result.expansions == 1 and calls["condition"] == 0
    assert result.best.reward == max(c.reward for c in result.best.parent.children)


def test_siblings_expanded_together_make_the_same_tree_in_one_call_per_family():
    rewards = {0: [1.0, 2.0, 0.5], 1: [0.1, 3.0, 0.2], 2: [0.3, 0.1, 0.4]}
    expand, condition, _ = _stub(rewards)
    alone = TreeSearch(expand, condition, max_depth=3).search(Pose(0, 0, 0), "m", math.inf)
    families = []

    def expand_siblings(nodes):
        assert all(n.belief is not None and not n.expanded for n in nodes)
        families.append([n.depth for n in nodes])
        return [expand(n) for n in nodes]

    together = TreeSearch(expand, condition, max_depth=3, expand_siblings=expand_siblings
                          ).search(Pose(0, 0, 0), "m", math.inf)
    assert together.complete and together.nodes == alone.nodes == 1 + 3 + 9 + 27
    assert together.expansions == alone.expansions == 1 + 3 + 9
    assert families == [[1, 1, 1]] + [[2, 2, 2]] * 3  # the root alone, then each family once
    assert together.best.pose == alone.best.pose
    assert together.best.backed_up(0.9) == alone.best.backed_up(0.9)


def test_a_deadline_while_siblings_are_conditioned_expands_none_of_them():
    expand, condition, calls = _stub({0: [1.0, 2.0, 0.5], 1: [0.1, 3.0, 0.2]})

    def slow_condition(parent, child):
        time.sleep(0.3)  # past the deadline while the first sibling's map is made
        return condition(parent, child)

    tree = TreeSearch(expand, slow_condition,
                      expand_siblings=lambda nodes: [expand(n) for n in nodes])
    result = tree.search(Pose(0, 0, 0), "m", time.perf_counter() + 0.2)
    assert result.expansions == 1 and calls["expand"] == 1 and calls["condition"] == 1
    assert not result.complete and result.best is not None
    assert not any(c.expanded for c in result.root_children)
