"""Median t_r of a campaign run's plans against their replay's (the plans the report counts,
experiments/report.plan_times), wall and CPU.

    python median_t_r.py RUN/plans.jsonl REPLAYED.jsonl [RUN2/plans.jsonl REPLAYED2.jsonl ...]"""
import json, statistics, sys
from bathyplan.experiments.report import plan_times
def recs(p): return [json.loads(l) for l in open(p)]
for run, rep in zip(sys.argv[1::2], sys.argv[2::2]):
    a, b = recs(run), recs(rep)
    print(run.split("campaign-")[1], len(plan_times(a)), "plans: campaign median t_r %.3f s (CPU %.3f s)" % (statistics.median(plan_times(a)), statistics.median(plan_times(a, "total_cpu_s"))),
          "| idle replay %.3f s (CPU %.3f s)" % (statistics.median(plan_times(b)), statistics.median(plan_times(b, "total_cpu_s"))))
