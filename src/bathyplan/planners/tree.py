"""Layer 1: the non-myopic tree search over viewpoints (the paper's §III-B; docs/design.md, "Planners").

Nodes are viewpoints. Expanding a node optimises one qUCB batch on that node's map over its
horizon region: the q candidates become its children, each with the edge reward (value per metre
of the Dubins path from the node, on the node's map) and a rollout value (sqrt(beta) E[sigma]
around the child, also on the node's map, so no conditioning is needed to create children). A
node's own belief (its map, and which seabed its path has swept) is made only when it is
expanded: its parent's conditioned on MBES data fantasised along the edge (the posterior mean as
observations), so there is one belief per expanded node and never one per candidate. The search
itself never looks inside a belief; the planner's callbacks do.

Selection is flat UCT on rewards normalised over the tree (exploration constant c), the backup
is the maximum (a node's value is the best ``reward + gamma x value`` among its children, or its
rollout while it has none), and the search is anytime: it stops at a deadline or when every node
above the maximum depth is expanded, and the best root child is its answer. Optionally
(``expand_siblings``) the children of a node are expanded together, for a planner that optimises
them in one batch.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bathyplan.world.vehicle import Pose


@dataclass
class Node:
    """A viewpoint in the search tree."""

    pose: Pose
    depth: int
    parent: Node | None = None
    reward: float = 0.0
    rollout: float = 0.0
    value: float = 0.0
    visits: int = 1
    children: list[Node] = field(default_factory=list)
    belief: Any = None
    expanded: bool = False

    def backed_up(self, gamma: float) -> float:
        """``reward + gamma x value``: what this child is worth to its parent."""
        return self.reward + gamma * self.value


@dataclass
class TreeResult:
    """What the search found.

    Attributes:
        best: the best root child, or ``None`` when the root could not be expanded.
        root_children: every child of the root (the candidates the answer was chosen from).
        complete: every node above the maximum depth was expanded.
        nodes: nodes in the tree, root included.
        expansions: nodes expanded.
        optimise_s, condition_s: time spent optimising candidates and conditioning maps.
    """

    best: Node | None
    complete: bool
    nodes: int
    expansions: int
    optimise_s: float
    condition_s: float
    root_children: list[Node] = field(default_factory=list)


@dataclass
class Expansion:
    """Children proposed for a node: poses, edge rewards and rollout values."""

    poses: list[Pose]
    rewards: np.ndarray
    rollouts: np.ndarray


class TreeSearch:
    """Flat-UCT tree search with a maximum backup.

    Args:
        expand: ``expand(node) -> Expansion`` (optimises the q candidates on ``node.belief``).
        condition: ``condition(parent, child) -> belief``: the child's belief.
        max_depth: deepest level of nodes (the root is depth 0).
        exploration: UCT constant on normalised values.
        gamma: discount of the backup.
        expand_siblings: ``expand_siblings(nodes) -> [Expansion]``: when given, a selected node
            that has a parent is expanded together with its unexpanded siblings, in one call
            (the planner then optimises their candidates in one batch). Their beliefs are made
            first; a deadline that passes before all are made expands none of them.
    """

    def __init__(
        self,
        expand: Callable[[Node], Expansion],
        condition: Callable[[Node, Node], Any],
        max_depth: int = 2,
        exploration: float = 12.0,
        gamma: float = 0.9,
        expand_siblings: Callable[[list[Node]], list[Expansion]] | None = None,
    ) -> None:
        self.expand_fn = expand
        self.condition_fn = condition
        self.max_depth = max_depth
        self.exploration = exploration
        self.gamma = gamma
        self.expand_siblings = expand_siblings

    def search(self, root_pose: Pose, root_belief: Any, deadline: float) -> TreeResult:
        """Search until ``deadline`` (a ``time.perf_counter()`` value) or completion."""
        root = Node(root_pose, 0, belief=root_belief)
        nodes, expansions = 1, 0
        optimise_s = condition_s = 0.0
        complete = False
        while time.perf_counter() < deadline:
            leaf = self._select(root)
            if leaf is None:
                complete = True
                break
            siblings = self.expand_siblings if leaf.parent is not None else None
            group = [c for c in leaf.parent.children if not c.expanded] \
                if siblings is not None and leaf.parent is not None else [leaf]
            for node in group:
                if node.belief is None:
                    t0 = time.perf_counter()
                    node.belief = self.condition_fn(node.parent, node)  # type: ignore[arg-type]
                    condition_s += time.perf_counter() - t0
                    if time.perf_counter() >= deadline:
                        break
            if time.perf_counter() >= deadline:
                break
            t0 = time.perf_counter()
            proposals = siblings(group) if siblings is not None else [self.expand_fn(leaf)]
            optimise_s += time.perf_counter() - t0
            for node, proposal in zip(group, proposals, strict=True):
                nodes += self._attach(node, proposal)
                expansions += 1
        best = max(root.children, key=lambda c: c.backed_up(self.gamma)) if root.children else None
        return TreeResult(best, complete, nodes, expansions, optimise_s, condition_s,
                          list(root.children))

    def _attach(self, node: Node, proposal: Expansion) -> int:
        """Give ``node`` the proposed children and back their values up; returns how many."""
        node.expanded = True
        for pose, reward, rollout in zip(proposal.poses, proposal.rewards, proposal.rollouts,
                                         strict=True):
            node.children.append(Node(pose, node.depth + 1, node, float(reward),
                                      float(rollout), float(rollout)))
        self._backup(node)
        return len(proposal.poses)

    def _expandable(self, node: Node) -> bool:
        if node.depth >= self.max_depth:
            return False
        if not node.expanded:
            return True
        return any(self._expandable(c) for c in node.children)

    def _select(self, root: Node) -> Node | None:
        if not self._expandable(root):
            return None
        values = [n.value for n in self._walk(root)] + [n.reward for n in self._walk(root)]
        low, high = min(values), max(values)
        span = (high - low) or 1.0
        node = root
        while node.expanded:
            options = [c for c in node.children if self._expandable(c)]
            total = sum(c.visits for c in node.children)

            def score(child: Node, total: int = total) -> float:
                q = (child.backed_up(self.gamma) - low) / span
                return q + self.exploration * math.sqrt(math.log(total + 1) / child.visits)

            node = max(options, key=score)
        return node

    def _backup(self, node: Node) -> None:
        current: Node | None = node
        while current is not None:
            current.visits += 1
            if current.children:
                current.value = max(c.backed_up(self.gamma) for c in current.children)
            current = current.parent

    def _walk(self, node: Node):
        yield node
        for child in node.children:
            yield from self._walk(child)
