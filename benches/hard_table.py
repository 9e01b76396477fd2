#!/usr/bin/env python3
"""The hard tasks, where the exact search is slow: exact beside lagrange and the learned mode.

The hard families of `make bench-peers` (seeded 1024 x 1024 low-risk maps,
tasks at least 500 or 900 moves apart where the safety constraint binds),
sampled the same way (side_by_side.sample, the same seeds), each task run by
every heuristic of --heuristics one after another, the order rotating from
map to map, the whole repeated --rounds times; a task's time is the median
over the rounds of riskplan's in-process time (set-up and inference
included, map loading excluded). For each family and heuristic: mean and
worst ms, mean labels expanded, SPL (the optimal length over the length
found, 1 when no route is longer), and the mean and worst against `exact`
in the same run.

usage:
  hard_table.py --riskplan BIN --out DIR [--rounds 3] [--heuristics exact,lagrange,lagrange-learned] [--sample-only]
"""
import argparse, json, pathlib, statistics, sys

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from side_by_side import run, sample  # noqa: E402

# (family, size, maps, tasks per map, least Manhattan distance, low-risk maximum, seed): bench-peers' hard ones.
FAMILIES = [
    ("hard1024-u001", 1024, 5, 4, 500, 0.001, 24001),
    ("hard1024-u0005", 1024, 5, 2, 900, 0.0005, 24002),
]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--riskplan", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--heuristics", default="exact,lagrange,lagrange-learned")
    p.add_argument("--sample-only", action="store_true", help="sample the tasks (kept in --out) and stop")
    a = p.parse_args()
    hs = a.heuristics.split(",")
    print("| family | tasks | heuristic | mean ms | worst ms | mean labels | SPL | mean / worst against exact |")
    print("|---|---|---|---|---|---|---|---|")
    for name, size, maps, tasks, mm, low, seed in FAMILIES:
        fam = pathlib.Path(a.out) / name
        fam.mkdir(parents=True, exist_ok=True)
        args = argparse.Namespace(riskplan=a.riskplan, size=size, maps=maps, tasks=tasks, min_manhattan=mm,
                                  low_max=low, seed=seed, binding=True)
        # sample() keeps only binding tasks (binding=True); a map may have none.
        files = [f for f in sample(args, fam) if any(l.strip() for l in open(f))]
        if a.sample_only:
            continue
        times, labels, lengths, optimal = {}, {}, {}, {}
        for rnd in range(a.rounds):
            for i, f in enumerate(files):
                order = hs[(i + rnd) % len(hs):] + hs[:(i + rnd) % len(hs)]
                for h in order:
                    pt = fam / "hard.jsonl"
                    run([a.riskplan, "eval", "--task-file", f, "--heuristic", h, "--per-task", str(pt)])
                    for k, d in enumerate(json.loads(l) for l in open(pt)):
                        if not d["binding"]:
                            continue
                        key = (f, k)
                        times.setdefault((h, key), []).append(d["time_us"] / 1e3)
                        labels[(h, key)] = d["labels_expanded"]
                        lengths[(h, key)] = d["length"]
                        optimal[key] = d["optimal_length"]
        keys = sorted(optimal)
        ms = {h: [statistics.median(times[(h, k)]) for k in keys] for h in hs}
        for h in hs:
            if not keys:
                break
            spl = statistics.mean(optimal[k] / lengths[(h, k)] if lengths[(h, k)] else 0.0 for k in keys)
            vs = f"{statistics.mean(ms[h]) / statistics.mean(ms['exact']):.2f} / {max(ms[h]) / max(ms['exact']):.2f}" \
                if "exact" in ms else ""
            print(f"| {name} | {len(keys)} | {h} | {statistics.mean(ms[h]):.1f} | {max(ms[h]):.1f} | "
                  f"{statistics.mean(labels[(h, k)] for k in keys):,.0f} | {100 * spl:.2f}% | {vs} |", flush=True)
        with open(fam / "hard-pertask.jsonl", "w") as o:
            for k in keys:
                o.write(json.dumps({"file": k[0], "task": k[1], "optimal_length": optimal[k],
                                    **{h + "_ms": statistics.median(times[(h, k)]) for h in hs},
                                    **{h + "_labels": labels[(h, k)] for h in hs}}) + "\n")


if __name__ == "__main__":
    main()
