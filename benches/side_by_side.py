#!/usr/bin/env python3
"""riskplan beside the exact C++ peers WC-A* and WC-EBBA*, in one interleaved run.

The machine is noisy, so solvers are compared only inside one run: for each
map, riskplan, WC-A* and WC-EBBA* run its tasks one after another (the order
rotating from map to map), and the whole is repeated ROUNDS times. Each
solver times every task with its own clock, in-process, set-up included and
map loading excluded, as the median of --reps repeats; a task's time is then
the median over the rounds. Lengths are checked against each other.

A family is either generated (seeded maps by `riskplan gen-maps`, tasks
sampled by `riskplan eval` at a least Manhattan distance and kept when
feasible and, with --binding, when the constraint binds) or read from task
files such as ../shared/bench/exact/thirds32-m*.tasks.jsonl (--tasks-from).

The peers are built as ../shared/bench/peers/README.md says; --roadhog names
the binary, --to-roadhog the converter. Output: one markdown row per family
on stdout, per-task JSON lines in OUT/FAMILY/pertask.jsonl.

usage:
  side_by_side.py --riskplan BIN --roadhog BIN --to-roadhog PY --out DIR \\
      --family NAME (--size N --maps K --tasks T --min-manhattan M --low-max X --seed S [--binding]
                     | --tasks-from GLOB [--binding]) [--reps R] [--rounds 3]
"""
import argparse, glob, json, os, pathlib, statistics, subprocess, sys

BUDGET = 105360  # floor(-ln(0.9) * 1e6), the peers' integer budget at epsilon 0.9


def run(cmd, env=None, capture=True):
    r = subprocess.run(cmd, env={**os.environ, **(env or {})}, capture_output=capture, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(map(str, cmd))} failed ({r.returncode}):\n{r.stderr[-2000:]}")
    return r.stdout


def sample(a, fam):
    """Generated maps and tasks: FAMILY/maps/*.npy with MAP.tasks.jsonl beside each."""
    maps = fam / "maps"
    if not list(maps.glob("*.tasks.jsonl")):
        run([a.riskplan, "gen-maps", "--kind", "random", "--size", str(a.size), "--count", str(a.maps), "--seed",
             str(a.seed), "--low-max", str(a.low_max), "--format", "npy", "--out", str(maps)])
        want = {m: [] for m in sorted(glob.glob(str(maps / "*.npy")))}
        total = lambda: sum(len(v) for v in want.values())
        seed = a.seed
        # --tasks per map where the maps have them, as many tasks in all, at most 12 rounds of sampling.
        while total() < a.tasks * a.maps and seed < a.seed + 12:
            pt = fam / "sample.jsonl"
            run([a.riskplan, "eval", "--maps", str(maps / "*.npy"), "--tasks", str(4 * a.tasks * a.maps), "--seed",
                 str(seed), "--min-manhattan", str(a.min_manhattan), "--heuristic", "exact", "--per-task", str(pt)])
            for line in open(pt):
                d = json.loads(line)
                keep = d["optimal_length"] is not None and (d["binding"] or not a.binding)
                if keep and total() < a.tasks * a.maps and len(want[d["map"]]) < 2 * a.tasks and [d["start"], d["goal"]] not in [[t["start"], t["goal"]] for t in want[d["map"]]]:
                    want[d["map"]].append({k: d[k] for k in ("start", "goal", "optimal_length", "shortest_ignoring_risk", "binding")})
            seed += 1
        for m, tasks in want.items():
            with open(m[:-4] + ".tasks.jsonl", "w") as f:
                f.writelines(json.dumps(t) + "\n" for t in tasks)
    return sorted(glob.glob(str(maps / "*.tasks.jsonl")))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for k in ("riskplan", "roadhog", "to_roadhog", "out", "family", "tasks_from"):
        p.add_argument("--" + k.replace("_", "-"))
    p.add_argument("--size", type=int)
    p.add_argument("--maps", type=int, default=1)
    p.add_argument("--tasks", type=int, default=20)
    p.add_argument("--min-manhattan", type=int, default=0)
    p.add_argument("--low-max", type=float, default=0.01)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--binding", action="store_true")
    p.add_argument("--reps", type=int, default=1)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--python", default=sys.executable)
    a = p.parse_args()
    fam = pathlib.Path(a.out) / a.family
    fam.mkdir(parents=True, exist_ok=True)
    files = sorted(glob.glob(a.tasks_from)) if a.tasks_from else sample(a, fam)
    work = []  # (map stem, task file holding only the kept tasks, roadhog dir, tasks)
    for f in files:
        tasks = [json.loads(l) for l in open(f) if l.strip()]
        if a.binding:
            tasks = [t for t in tasks if t.get("binding")]
        if not tasks:
            continue
        stem = pathlib.Path(f).name[: -len(".tasks.jsonl")]
        npy = str(pathlib.Path(f).with_name(stem + ".npy"))
        kept = fam / "kept" / (stem + ".tasks.jsonl")
        kept.parent.mkdir(parents=True, exist_ok=True)
        with open(kept, "w") as o:
            o.writelines(json.dumps({**t, "map": os.path.abspath(npy)}) + "\n" for t in tasks)
        rh = fam / "roadhog" / stem
        if not (rh / "tasks.txt").exists():
            run([a.python, a.to_roadhog, npy, str(kept), str(rh)])
        work.append((stem, kept, rh, tasks))
    times = {}  # (solver, stem, k) -> [us per round]
    lengths = {}
    for rnd in range(a.rounds):
        for i, (stem, kept, rh, tasks) in enumerate(work):
            order = ["riskplan", "WC_A", "WC_EBBA"]
            order = order[(i + rnd) % 3:] + order[: (i + rnd) % 3]
            for solver in order:
                if solver == "riskplan":
                    pt = fam / "riskplan.jsonl"
                    run([a.riskplan, "eval", "--task-file", str(kept), "--heuristic", "exact", "--repeat", str(a.reps),
                         "--per-task", str(pt)])
                    rows = [json.loads(l) for l in open(pt)]
                    for k, d in enumerate(rows):
                        times.setdefault((solver, stem, k), []).append(d["time_us"])
                        lengths[(solver, stem, k)] = d["length"]
                else:
                    out = run([a.roadhog, "--alg", solver, "--input", str(rh / "map.xy"), "--start", "1", "--goal", "2",
                               "--constraint", "100", "--zero", "--noheader"],
                              env={"WC_BUDGET": str(BUDGET), "WC_TASKS": str(rh / "tasks.txt"), "WC_REPS": str(a.reps)})
                    rows = [l.split() for l in out.splitlines() if l.startswith("TASK")]
                    for k, f in enumerate(rows):
                        times.setdefault((solver, stem, k), []).append(float(f[8]) / 1e3)  # own_med, ns
                        lengths[(solver, stem, k)] = int(f[3]) or None
    per = {s: [] for s in ("riskplan", "WC_A", "WC_EBBA")}
    mismatches = 0
    with open(fam / "pertask.jsonl", "w") as o:
        for stem, kept, rh, tasks in work:
            for k, t in enumerate(tasks):
                row = {"map": stem, "start": t["start"], "goal": t["goal"], "optimal_length": t.get("optimal_length")}
                for s in per:
                    us = statistics.median(times[(s, stem, k)])
                    per[s].append(us)
                    row[s + "_us"] = us
                    row[s + "_length"] = lengths[(s, stem, k)]
                if len({row[s + "_length"] for s in per}) > 1:
                    mismatches += 1
                o.write(json.dumps(row) + "\n")
    n = len(per["riskplan"])
    if n == 0:
        print(f"| {a.family} | 0 | no such tasks | | | | | |")
        return
    ms = lambda v: f"{statistics.median(v) / 1e3:.3g} / {statistics.mean(v) / 1e3:.3g} / {max(v) / 1e3:.3g}"
    best = [min(x, y) for x, y in zip(per["WC_A"], per["WC_EBBA"])]
    ratio = lambda peer: statistics.median(r / q for r, q in zip(per["riskplan"], peer))
    mean_ratio = statistics.mean(per["riskplan"]) / min(statistics.mean(per["WC_A"]), statistics.mean(per["WC_EBBA"]))
    worst_ratio = max(per["riskplan"]) / min(max(per["WC_A"]), max(per["WC_EBBA"]))
    print(f"| {a.family} | {n} | {ms(per['riskplan'])} | {ms(per['WC_A'])} | {ms(per['WC_EBBA'])} | "
          f"{ratio(per['WC_A']):.2f} / {ratio(per['WC_EBBA']):.2f} / {ratio(best):.2f} | {mean_ratio:.2f} / {worst_ratio:.2f} | {mismatches} |")


if __name__ == "__main__":
    main()
