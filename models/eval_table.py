#!/usr/bin/env python3
"""The paper's Table I beside ours, from `make eval-table`'s JSON.

    python3 models/eval_table.py out/eval/test [--val out/eval/val] [--png out/eval/table1.png]
    python3 models/eval_table.py out/eval/val --sweep 1 1.5 2 3 4

Reads DIR/<set>-<search>.json (riskplan eval --json-out) for the sets
random16, random24, random32, city16 and the searches asd-paper and asd,
prints one Markdown table per search (labels expanded on feasible tasks
and on the binding subset, search and heuristic ms, SPL, the change
against Manhattan, and the paper's figures where it has them), and draws
labels expanded per heuristic per size as grouped bars with the paper's
bars beside ours (matplotlib when it is installed; otherwise the picture
is skipped and said so). With --val, the validation maps' cut and SPL
stand beside the test maps' (asd-paper). With --sweep, it prints instead
riskmap2's cut and SPL per off-route weight on DIR (<set>-w<W>.json, the
Manhattan baseline from <set>-asd-paper.json): the validation sweep.
"""

import argparse
import glob
import json
import os
import sys

# Xiang & Chen, Table I (asd-paper search, feasible tasks): nodes explored,
# search ms, SPL. The city and Riskmap-state figures are from the text.
PAPER = {
    ("random16", "manhattan"): (58.48, 1.50, 1.0),
    ("random16", "riskmap2"): (35.38, 1.14, 0.9958),
    ("random24", "manhattan"): (258.18, 7.61, 1.0),
    ("random24", "riskmap2"): (214.96, 6.33, 0.9755),
    ("random32", "manhattan"): (826.14, 27.19, 1.0),
    ("random32", "riskmap2"): (754.19, 24.55, 0.9827),
}
PAPER_CUT = {("random16", "riskmap2"): 39.5, ("random24", "riskmap2"): 16.75, ("random32", "riskmap2"): 8.71,
             ("city16", "riskmap2"): 53.5, ("random16", "state"): 19.23}
SETS = ["random16", "random24", "random32", "city16"]


def load(d, s, search):
    """DIR/<set>-<search>.json, with the heuristics of DIR/<set>-<search>+<name>.json (the same
    tasks, run apart: `state` on random16) appended to its results."""
    if d is None:
        return None
    p = os.path.join(d, f"{s}-{search}.json")
    if not os.path.exists(p):
        return None
    rep = json.load(open(p))
    for extra in sorted(glob.glob(os.path.join(d, f"{s}-{search}+*.json"))):
        have = {h["heuristic"] for h in rep["results"]}
        rep["results"] += [h for h in json.load(open(extra))["results"] if h["heuristic"] not in have]
    return rep


def cut_of(h, base):
    """The cut in labels against Manhattan, in percent (positive: fewer)."""
    b = base["feasible"]["nodes_explored_mean"] if base else 0
    return 100 * (1 - h["feasible"]["nodes_explored_mean"] / b) if b > 0 else None


def fmt_cut(c):
    """A cut as the table prints it: -44.8% for 44.8% fewer labels, blank when there is none."""
    return "" if c is None else f"{-c:+.1f}%"


def manhattan(rep):
    return next((h for h in rep["results"] if h["heuristic"] == "manhattan"), None) if rep else None


def table(d, search, val=None):
    rows = []
    with_val = val is not None and search == "asd-paper"
    head = ("| map (feasible / binding) | heuristic | labels | vs Manhattan | paper's cut | binding labels | "
            "search ms | heuristic ms | SPL | paper SPL |" + (" val: vs Manhattan | val SPL |" if with_val else ""))
    rows.append(head)
    rows.append("|---" * (head.count("|") - 1) + "|")
    for s in SETS:
        rep = load(d, s, search)
        if rep is None:
            continue
        base = manhattan(rep)
        vrep = load(val, s, search) if with_val else None
        vbase = manhattan(vrep)
        for h in rep["results"]:
            f, b = h["feasible"], h["binding"]
            vs = fmt_cut(cut_of(h, base) if h is not base else None)
            # The paper's Riskmap2.0 row is beside both decodes of our model.
            key = (s, h["heuristic"].removesuffix("-argmax"))
            paper = PAPER.get(key) if search == "asd-paper" else None
            pcut = PAPER_CUT.get(key) if search == "asd-paper" else None
            rows.append(
                f"| {s} ({f['tasks']} / {b['tasks']}) | {h['heuristic']} | {f['nodes_explored_mean']:.2f} | {vs} | "
                f"{'-' + format(pcut, '.2f') + '%' if pcut else ''} | {b['nodes_explored_mean']:.2f} | "
                f"{f['search_ms_mean']:.3f} | {f['heuristic_ms_mean']:.3f} | {100 * f['spl']:.2f}% | "
                f"{format(100 * paper[2], '.2f') + '%' if paper else ''} |" + (valcells(h, vrep, vbase) if with_val else ""))
    return "\n".join(rows)


def valcells(h, vrep, vbase):
    """The validation maps' cut and SPL of the row's heuristic (blank when it was not run there)."""
    v = next((x for x in vrep["results"] if x["heuristic"] == h["heuristic"]), None) if vrep else None
    if v is None:
        return "  |  |"
    return f" {fmt_cut(cut_of(v, vbase) if v is not vbase else None)} | {100 * v['feasible']['spl']:.2f}% |"


def sweep(d, weights):
    rows = ["| map | off-route weight | riskmap2 labels | vs Manhattan | SPL |", "|---|---|---|---|---|"]
    for s in SETS:
        base = manhattan(load(d, s, "asd-paper"))
        for w in weights:
            p = os.path.join(d, f"{s}-w{w}.json")
            if not os.path.exists(p):
                continue
            h = json.load(open(p))["results"][0]
            rows.append(f"| {s} | {w} | {h['feasible']['nodes_explored_mean']:.2f} | {fmt_cut(cut_of(h, base))} | "
                        f"{100 * h['feasible']['spl']:.2f}% |")
    return "\n".join(rows)


def legs(d):
    rows = ["| map | grid route m | straight legs m | saved | grid waypoints | straight waypoints |", "|---|---|---|---|---|---|"]
    for s in SETS:
        rep = load(d, s, "asd")
        if rep is None or "straight_legs" not in rep:
            continue
        l = rep["straight_legs"]
        rows.append(f"| {s} | {l['grid_m_mean']:.1f} | {l['flown_m_mean']:.1f} | "
                    f"{l['metres_saved_mean']:.1f} m ({100 * l['metres_saved_mean'] / max(l['grid_m_mean'], 1e-9):.1f}%) | "
                    f"{l['grid_waypoints_mean']:.2f} | {l['straight_waypoints_mean']:.2f} |")
    return "\n".join(rows)


def picture(d, png):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print(f"(no picture: matplotlib is not installed; pip install matplotlib, then run again for {png})")
        return
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, search in zip(axes, ["asd-paper", "asd"]):
        names, groups = [], {}
        for s in SETS:
            rep = load(d, s, search)
            if rep is None:
                continue
            names.append(s)
            for h in rep["results"]:
                groups.setdefault(h["heuristic"], {})[s] = h["feasible"]["nodes_explored_mean"]
            if search == "asd-paper":
                for h in ("manhattan", "riskmap2"):
                    if (s, h) in PAPER:
                        groups.setdefault(f"paper {h}", {})[s] = PAPER[(s, h)][0]
        keys = list(groups)
        width = 0.8 / max(len(keys), 1)
        for k, key in enumerate(keys):
            xs = [i + k * width for i, s in enumerate(names) if s in groups[key]]
            ys = [groups[key][s] for s in names if s in groups[key]]
            ax.bar(xs, ys, width, label=key, hatch="//" if key.startswith("paper") else None,
                   edgecolor="black" if key.startswith("paper") else None, linewidth=0.5)
        ax.set_xticks([i + 0.4 - width / 2 for i in range(len(names))], names)
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_ylabel("labels expanded (feasible tasks)")
        ax.set_title(f"--search {search}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    print(f"picture: {png}")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir")
    p.add_argument("--png")
    p.add_argument("--val", help="the validation maps' results, beside the test maps'")
    p.add_argument("--sweep", nargs="+", help="print riskmap2's cut per off-route weight instead")
    a = p.parse_args()
    if a.sweep:
        print(f"riskmap2 per off-route weight on {a.dir} (asd-paper, feasible tasks):\n")
        print(sweep(a.dir, a.sweep))
        return
    for search in ["asd-paper", "asd"]:
        print(f"\n--search {search} (ours beside the paper's Table I):\n")
        print(table(a.dir, search, a.val))
    print("\nStraight legs on the optimal routes (feasible tasks):\n")
    print(legs(a.dir))
    if a.png:
        picture(a.dir, a.png)


if __name__ == "__main__":
    sys.exit(main())
