"""Time stacked_qucb (5 maps x 2 restarts, q 3, 64 samples) with and without the closed form."""
import statistics, time, sys
from pathlib import Path
import numpy as np, torch
torch.set_num_threads(1)
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.registry import make_map
from bathyplan.map.posterior import PosteriorStack
from bathyplan.planners.acquisition import stacked_qucb
from botorch.utils.sampling import draw_sobol_normal_samples
run = Path(sys.argv[1]); d = float(sys.argv[2])
scenario, config = load_run_scenario(run)
online = make_map(scenario, config)
online.load(run / "checkpoints" / f"map_{d:08.1f}m.pt")
post = online.posterior()
rng = np.random.default_rng(0)
maps = [post] + [post.condition(np.full(40, x0), np.linspace(50, 250, 40), np.zeros(40)) for x0 in (60, 120, 180, 240)]
stack = PosteriorStack(maps)
samples = torch.stack([draw_sobol_normal_samples(3, 64, dtype=torch.float64, seed=s) for s in range(5)])
discs = torch.tensor([(0.0, 0.0, 10.0)] * 5, dtype=torch.float64)
which = torch.arange(5).repeat_interleave(2)
pts = torch.rand(10, 3, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * 300
print("inducing", len(post.inducing))
for cf in (False, True, False, True):
    spent = []
    for _ in range(300):
        t0 = time.process_time()
        x = pts.clone().requires_grad_(True)
        v = stacked_qucb(stack, x, which, samples, 100.0, "none", discs, cf)
        (g,) = torch.autograd.grad(v.sum(), x)
        spent.append(time.process_time() - t0)
    print(cf, "%.3f ms" % (1e3 * statistics.median(spent)))
