"""How far each training loss's float32 gradient is from the exact one, on the same parameters
and the same minibatch (results/loss-numerics/README.md).

    python grad_accuracy.py [SCENARIO] [METRES]     (default sh2007-5ha 600; BATHYPLAN_DATA set)

A lawn-mower's first METRES of beams, the default map trained METRES steps on them; then, on
20 minibatches, GPyTorch's ELBO and the direct one (map/elbo.py) in float32 against GPyTorch's
ELBO in float64 with the same parameters and float32's jitter: the relative error of each
parameter's gradient (median and largest over the minibatches), of each inducing point's
(95th percentile and largest over the points), and, on the last minibatch, the absolute errors
beside the exact gradients' sizes (Adam's eps is 1e-4)."""
import copy, sys
import gpytorch
import numpy as np, torch
from bathyplan.config import RunConfig
from bathyplan.map import elbo
from bathyplan.map.svgp import MapConfig
from bathyplan.registry import make_planner
from bathyplan.survey.loop import run_survey
from bathyplan.survey.mapping import scenario_map
from bathyplan.world.scenarios import load_scenario
torch.set_num_threads(1)
name = sys.argv[1] if len(sys.argv) > 1 else "sh2007-5ha"
budget = float(sys.argv[2]) if len(sys.argv) > 2 else 600.0
sc = load_scenario(name)
cfg = RunConfig().replace("survey", budget=budget)
res = run_survey(sc, make_planner("lawnmower", sc, cfg), cfg)
b = {k: np.asarray(v) for k, v in res.beams.as_dict().items()}
omega = np.stack([b["omega_xx"], b["omega_xy"], b["omega_yy"]], 1)
m = scenario_map(sc, MapConfig(), seed=0)
m.add_beams(b["x"], b["y"], b["z"], omega)
m.train(int(budget))  # about what a survey has trained by then

def grads(model, lik, x, z, loss_kind, n):
    model.zero_grad(set_to_none=True); lik.zero_grad(set_to_none=True)
    if loss_kind == "direct":
        loss = elbo.variational_elbo_loss(model, lik, x, z, n)
    else:
        mll = gpytorch.mlls.VariationalELBO(lik, model, num_data=n)
        loss = -mll(model(x), z)
    loss.backward()
    out = {k: p.grad.detach().double().clone() for k, p in model.named_parameters()}
    out.update({"lik." + k: p.grad.detach().double().clone() for k, p in lik.named_parameters()})
    return out

m.model.train(); m.likelihood.train()
m64 = copy.deepcopy(m.model).double(); l64 = copy.deepcopy(m.likelihood).double()
n = m._elbo_num_data()
rows = {}
for trial in range(20):
    x, z = m._minibatch()
    j = gpytorch.settings.variational_cholesky_jitter.value(torch.float32)
    with gpytorch.settings.variational_cholesky_jitter(float_value=j, double_value=j):
        ref = grads(m64, l64, x.double(), z.double(), "gpytorch", n)
    for kind in ("gpytorch", "direct"):
        g = grads(m.model, m.likelihood, x, z, kind, n)
        for k in ref:
            err = (g[k] - ref[k]).norm() / ref[k].norm().clamp_min(1e-30)
            rows.setdefault((kind, k), []).append(float(err))
        ind = "variational_strategy.inducing_points"
        per = (g[ind] - ref[ind]).norm(dim=-1) / ref[ind].norm(dim=-1).clamp_min(1e-30)
        rows.setdefault((kind, "inducing per-point rel err p95"), []).append(float(per.quantile(0.95)))
        rows.setdefault((kind, "inducing per-point rel err max"), []).append(float(per.max()))
for (kind, k), v in sorted(rows.items(), key=lambda t: (t[0][1], t[0][0])):
    print(f"{k.split('.')[-1][:34]:<34} {kind:<9} median rel err {np.median(v):.2e}  max {np.max(v):.2e}")
# absolute sizes against Adam's eps, last minibatch
ind = "variational_strategy.inducing_points"
for kind in ("gpytorch", "direct"):
    g = grads(m.model, m.likelihood, x, z, kind, n)
    for key in (ind, "variational_strategy._variational_distribution.chol_variational_covar",
                "variational_strategy._variational_distribution.variational_mean"):
        e = (g[key] - ref[key]).abs().flatten(); r = ref[key].abs().flatten()
        print(kind, key.split('.')[-1], "abs err quantiles 50/95/max %.1e %.1e %.1e" % tuple(e.quantile(torch.tensor([.5,.95,1.0], dtype=e.dtype)).tolist()),
              "| true |g| 5/50/95 %.1e %.1e %.1e" % tuple(r.quantile(torch.tensor([.05,.5,.95], dtype=r.dtype)).tolist()),
              "| share of coords with |true g| < 1e-5: %.2f" % float((r < 1e-5).double().mean()))
