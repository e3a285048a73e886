"""Settings of the Bayesian-optimisation planners (the ``[bo]`` table of a TOML file)."""

from __future__ import annotations

from dataclasses import dataclass

from bathyplan.errors import ConfigError

MEAN_TERMS = ("signed", "absolute", "none")
"""The UCB's mean term: the anomaly as the paper has it (``signed``: shallow seabed scores higher,
deep seabed lower), its absolute value (a pit counts as much as a bank), or none (sigma alone)."""

FRONTIER_IN_BATCH = ("never", "below_root", "always")
"""Where the frontier points take places in a node's batch of q children: at no node (they are
added to the q qUCB points), at the nodes below the root (the root keeps all its candidates;
the look-ahead is cheaper), or at every node (a tree of the paper's size)."""

ENDGAME_ORDERS = ("nearest", "worth")
"""The endgame tour's order: the nearest gap next, or the gap of most area per metre of the leg."""

ENDGAME_LENGTHS = ("ordered", "nearest")
"""Which tour's length the endgame's triggers weigh against the budget: the tour in
``endgame_order`` (as it would be flown), or the nearest-neighbour tour (the shortest the greedy
tour finds: what closing every gap costs at least)."""

ENDGAME_ROUTES = ("ordered", "shortest")
"""Which gap the endgame flies to next: the ordered tour's first, or the first of the shortest
route the local search finds through the gaps the ordered tour reaches within the budget
(:func:`bathyplan.planners.endgame.budget_route`)."""

OPENINGS = ("auto", "none", "perimeter")
"""What a planner flies before its first informative plan: its own default (``auto``), nothing,
or one round of the area inset by half a swath (:mod:`bathyplan.planners.opening`)."""

UNSWEPT_SIGMAS = ("relief", "unseen", "slope")
"""What seabed no beam has reached is valued at: unseen seabed, more beside steep seabed
(``relief``); unseen seabed, relative sigma 1 (``unseen``); the slope floor (``slope``). See
:mod:`bathyplan.planners.swept`."""


@dataclass(frozen=True)
class BOConfig:
    """Parameters of the BO planners (paper Table I, and the values it leaves open).

    Attributes:
        objective: path value integrand, ``ucb`` (the paper's) or ``variance`` (posterior
            variance reduction); see :mod:`bathyplan.planners.value`.
        beta: UCB weight in layer 1 and in the path value (paper: 100), relative units.
        q: candidates per qUCB batch, the tree's branching (paper: 3).
        exploration: UCT constant on normalised rewards (paper: 12).
        gamma: discount of the maximum backup (paper: 0.9).
        max_depth: deepest tree level (paper: 2).
        horizon_radius: half-width of a non-root node's search box, m.
        root_whole_area: the root's candidates come from the whole search region (not only its
            horizon box), and every node's include the nearest point of area-wide maximum
            sigma and the nearest centre of the densest unseen seabed.
        frontier_to_area_edge: the frontier search sees the whole area up to its edge, not only
            the search region (see ``_BOPlanner._frontier``; docs/design.md, "Planners").
        frontier_in_batch: at which nodes the frontier points are part of the batch of q
            children, qUCB optimising the other q - k beside them (BoTorch's ``X_pending``):
            ``never`` (the default: q + 2 children per node), ``below_root`` or ``always`` (q
            children per node, as in the paper); see :data:`FRONTIER_IN_BATCH`. Needs
            ``root_whole_area``.
        unswept_as_unseen: seabed no beam has reached is valued as unseen (relative sigma at
            least 1), whatever the map interpolates there (see :mod:`bathyplan.planners.swept`).
        unswept_sigma: with ``unswept_as_unseen``, what an unswept cell's relative sigma is
            raised to: ``relief`` (the default: at least 1, and beside steep seabed the slope
            of the map's mean at the nearest beam times the distance to it, up to a
            lengthscale), ``unseen`` (1 wherever it lies) or ``slope`` (the evaluator's slope
            floor, at most 1); see :mod:`bathyplan.planners.swept`, docs/design.md, "Planners".
        unswept_prior_mean: with ``unswept_as_unseen``, such seabed also takes the prior's mean
            (anomaly 0) in the UCB integrand, not the map's extrapolation, in proportion to the
            share of a cell no beam has reached: unseen seabed is the prior, mean and sigma
            (docs/design.md, "Planners").
        mean_term: the UCB's mean term in layer 1 and the path value: ``none`` (the default:
            sigma alone), ``signed`` (the paper's; shallow seabed scores higher, deep seabed
            lower) or ``absolute`` (a pit counts as much as a bank); docs/design.md, "Planners".
        coverage_cell: side of the cells of that coverage belief, m; ``value_cell`` must be a
            whole multiple of it. A cell counts as reached when one beam falls in it, so it
            should be wider than the sonar's across-track beam spacing (docs/design.md,
            "Planners").
        value_outside_area: seabed outside the survey area that a swath or a rollout disc
            reaches is valued like seabed inside, by the map's sigma there (the default, the
            behaviour every campaign so far flew); False: it is worth nothing, in the path
            value, the variance objective and the rollout. Outside the area no beam is wanted,
            and the map's sigma there is the prior's as soon as the beams are a lengthscale
            away, so with True an edge along the area's boundary is valued for seabed no one
            asked for. False is worse all the same (campaign-v16p): the planners then leave
            the area's edge strip (docs/design.md, "Seabed outside the area").
        border_margin: the search region is the survey area shrunk by this, m.
        path_margin: a path leaving the area by more than this is penalised, m.
        exclusion_turning_radii: viewpoints closer than this many turning radii to a node's pose
            are excluded from its search (a viewpoint there means a loop).
        edge_headings: arrival headings tried per tree edge (the best one is the edge's value
            and the child's pose).
        rollout_radius, rollout_samples: the rollout's disc radius (m) and sample count.
        rollout_after_edge: a child's rollout counts the seabed its own edge sweeps as swept
            (sigma at most that of swept seabed), not at the parent map's sigma: the edge's
            reward has counted it. Without it (the paper's rollout, the default) a high-sigma
            place is worth more as the end of a branch than as the next viewpoint, and the
            tree can keep leaving it for later. campaign-v15p did not show it as good as the
            default (:class:`~bathyplan.planners.value.EdgeCells`; docs/design.md, "The
            rollout after its edge").
        endgame: once the tour through every gap left (groups of unswept seabed at least
            ``endgame_gap`` m from every beam), times ``endgame_margin``, is as long as the
            remaining budget, the planner flies that tour (in ``endgame_order``) instead of its
            tree or UCB optimum (outcome ``endgame``; never without a budget; on by default
            since campaign-v17, with ``endgame_order = "worth"``:
            :mod:`bathyplan.planners.endgame`, docs/design.md, "The endgame").
        endgame_gap: how far from every beam unswept seabed must lie to count as a gap, m.
        endgame_margin: safety factor on the tour's length, which counts straight transits to
            one point per gap and not the pass each gap needs (at least 1).
        endgame_order: the tour's order: ``worth`` (each next the gap of most area per metre
            of the leg to it; campaign-v17, the default) or ``nearest`` (each next gap the
            nearest, the pilot's; docs/design.md, "The endgame").
        endgame_length: which tour's length the triggers weigh against the budget:
            ``ordered`` (the tour in ``endgame_order``) or ``nearest`` (the nearest-neighbour
            tour, the least the greedy tour finds to close every gap). With the order by worth
            the ordered tour zig-zags, so ``ordered`` starts the endgame earlier than the gaps
            need; ``nearest`` separates when the gaps need the budget from which gap goes
            first. The same with ``endgame_order = "nearest"``.
        endgame_route: which gap the endgame flies to next: ``ordered`` (the first of the
            tour in ``endgame_order``; the default) or ``shortest`` (the first of the shortest
            route the local search finds through the gaps that tour reaches within the
            remaining budget over ``endgame_margin``, then any other gap that still fits: the
            order picks the gaps, the route the order they are flown in; docs/design.md, "The
            endgame's route"). The triggers are the same either way.
        opening: ``perimeter``: before anything else the planner flies once round the area,
            inset by half the swath at the chart's shallowest depth, so the strip along the
            edge, where the map would extrapolate from one side, is swept first (outcome
            ``opening``; only where the round is at most half the budget;
            :mod:`bathyplan.planners.opening`, docs/design.md, "The perimeter opening");
            ``none``: no round; ``auto`` (the default): the planner's own, ``perimeter`` for
            the non-myopic planner (campaign-v20) and the myopic one (campaign-v22m).
        heading_initial, heading_iterations, heading_beta: layer-2 design size, BO steps, UCB weight.
        value_step, value_across, value_cell: path-value sampling along (m) and across the
            swath, and the side of the cells swept seabed is counted in (m).
        fantasy_step, fantasy_across: fantasised MBES sampling along (m) and across the swath.
        num_restarts, raw_samples, maxiter, mc_samples: ``optimize_acqf`` and qUCB settings.
        mc_ftol: L-BFGS-B on the Monte Carlo qUCB stops once an iteration improves it by less
            than this share of its value; 0 (the default) keeps L-BFGS-B's own tolerance,
            2.2e-9. The 64-sample estimate is itself uncertain by about 1 % of its value
            (docs/design.md, "Planner time"); the analytic UCB always keeps L-BFGS-B's own.
        closed_form_gradient: BoTorch's optimiser differentiates the map's joint posterior in
            closed form rather than by autograd through the kernel: the same values,
            gradients equal to rounding, faster. ``auto`` (the default): the planner's own,
            on for the non-myopic planner (campaign-v26) and off for the myopic one, whose
            campaigns flew without it (it changes decisions at the rounding level;
            docs/design.md, "Planner time").
        batch_siblings: the tree expands a node's children together, their qUCB restarts
            optimised in one batched L-BFGS-B on all their maps at once (in each box's unit
            square), instead of one ``optimize_acqf`` per child: faster, other rounding and
            other iterations, so other decisions. ``auto`` (the default): on wherever it can
            be, q >= 2 and ``frontier_in_batch = "never"`` (campaign-v26; docs/design.md,
            "campaign-v26's verdict"); ``true`` needs both; ``closed_form_gradient`` applies
            to the batch too. Only the non-myopic planner has a tree.
    """

    objective: str = "ucb"
    beta: float = 100.0
    q: int = 3
    exploration: float = 12.0
    gamma: float = 0.9
    max_depth: int = 2
    horizon_radius: float = 60.0
    root_whole_area: bool = True
    frontier_to_area_edge: bool = True
    frontier_in_batch: str = "never"
    unswept_as_unseen: bool = True
    unswept_sigma: str = "relief"
    unswept_prior_mean: bool = True
    mean_term: str = "none"
    coverage_cell: float = 4.0
    value_outside_area: bool = True
    border_margin: float = 10.0
    path_margin: float = 20.0
    exclusion_turning_radii: float = 3.0
    edge_headings: int = 4
    rollout_radius: float = 15.0
    rollout_samples: int = 64
    rollout_after_edge: bool = False
    endgame: bool = True
    endgame_gap: float = 5.0
    endgame_margin: float = 1.5
    endgame_order: str = "worth"
    endgame_length: str = "ordered"
    endgame_route: str = "ordered"
    opening: str = "auto"
    heading_initial: int = 6
    heading_iterations: int = 6
    heading_beta: float = 4.0
    value_step: float = 2.0
    value_across: int = 12
    value_cell: float = 4.0
    fantasy_step: float = 4.0
    fantasy_across: int = 8
    num_restarts: int = 2
    raw_samples: int = 64
    maxiter: int = 30
    mc_samples: int = 64
    mc_ftol: float = 0.0
    closed_form_gradient: bool | str = "auto"
    batch_siblings: bool | str = "auto"

    def __post_init__(self) -> None:
        for name in ("q", "max_depth", "heading_initial", "value_across", "fantasy_across",
                     "num_restarts", "raw_samples", "maxiter", "mc_samples", "rollout_samples",
                     "edge_headings"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < (0 if name == "max_depth" else 1):
                raise ConfigError(f"BOConfig.{name} must be a positive integer, got {value!r}")
        for name in ("beta", "horizon_radius", "value_step", "fantasy_step", "rollout_radius",
                     "exclusion_turning_radii", "value_cell", "coverage_cell", "endgame_gap"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"BOConfig.{name} must be positive")
        ratio = self.value_cell / self.coverage_cell
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ConfigError(f"BOConfig.value_cell ({self.value_cell}) must be a whole multiple "
                              f"of coverage_cell ({self.coverage_cell})")
        for name, choices in (("mean_term", MEAN_TERMS), ("frontier_in_batch", FRONTIER_IN_BATCH),
                              ("unswept_sigma", UNSWEPT_SIGMAS), ("endgame_order", ENDGAME_ORDERS),
                              ("endgame_length", ENDGAME_LENGTHS), ("endgame_route", ENDGAME_ROUTES),
                              ("opening", OPENINGS)):
            if getattr(self, name) not in choices:
                raise ConfigError(f"BOConfig.{name} must be one of {choices}, got "
                                  f"{getattr(self, name)!r}")
        if not self.endgame_margin >= 1.0:
            raise ConfigError(f"BOConfig.endgame_margin must be at least 1, got "
                              f"{self.endgame_margin!r}")
        if not 0.0 <= self.mc_ftol < 1.0:
            raise ConfigError(f"BOConfig.mc_ftol must lie in [0, 1), got {self.mc_ftol!r}")
        for name in ("closed_form_gradient", "batch_siblings"):
            if getattr(self, name) not in (True, False, "auto"):
                raise ConfigError(f"BOConfig.{name} must be true, false or 'auto', got "
                                  f"{getattr(self, name)!r}")
        if self.batch_siblings is True and not self.can_batch_siblings:
            raise ConfigError("BOConfig.batch_siblings needs q >= 2 and frontier_in_batch = "
                              f"'never' (got q = {self.q}, {self.frontier_in_batch!r})")
        if self.objective not in ("ucb", "variance"):
            raise ConfigError(f"BOConfig.objective must be 'ucb' or 'variance', got "
                              f"{self.objective!r}")

    @property
    def can_batch_siblings(self) -> bool:
        """Whether a node's children can be optimised in one batch: a qUCB batch (q >= 2)
        with no pending frontier points in it."""
        return self.q >= 2 and self.frontier_in_batch == "never"
