"""Two trainings of the same beams in float64, GPyTorch's ELBO and the direct one: the largest
parameter difference after 1-60 steps (docs/design.md, "The training step without GPyTorch's
overhead"). python loss_drift.py (BATHYPLAN_DATA set)."""
import numpy as np, torch
from bathyplan.config import RunConfig
from bathyplan.map.svgp import MapConfig
from bathyplan.registry import make_planner
from bathyplan.survey.loop import run_survey
from bathyplan.survey.mapping import scenario_map
from bathyplan.world.scenarios import load_scenario
torch.set_num_threads(1)
sc = load_scenario("sh2007-5ha")
cfg = RunConfig().replace("survey", budget=300.0)
res = run_survey(sc, make_planner("lawnmower", sc, cfg), cfg)
b = {k: np.asarray(v) for k, v in res.beams.as_dict().items()}
omega = np.stack([b["omega_xx"], b["omega_xy"], b["omega_yy"]], 1)

def make(dtype, loss):
    m = scenario_map(sc, MapConfig(dtype=dtype, training_loss=loss), seed=0)
    m.add_beams(b["x"], b["y"], b["z"], omega)
    return m
def named(m):
    d = {("model." + n): p.detach().double().clone() for n, p in m.model.named_parameters()}
    d.update({("lik." + n): p.detach().double().clone() for n, p in m.likelihood.named_parameters()})
    return d
a, d = make("float64", "gpytorch"), make("float64", "direct")
for step in range(1, 61):
    a.train(1); d.train(1)
    if step in (1, 2, 3, 5, 10, 20, 30, 40, 60):
        na, nd = named(a), named(d)
        print(step, {k.split('.')[-1]: "%.1e" % (nd[k] - na[k]).abs().max().item() for k in na}, flush=True)
