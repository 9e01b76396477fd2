#!/usr/bin/env python3
"""The paper's Table I beside ours, from `make eval-table`'s JSON.

    python3 models/eval_table.py out/eval [--png out/eval/table1.png]

Reads out/eval/<set>-<search>.json (riskplan eval --json-out) for the sets
random16, random24, random32, city16 and the searches asd-paper and asd,
prints one Markdown table per search (labels expanded on feasible tasks
and on the binding subset, search and heuristic ms, SPL, the change
against Manhattan, and the paper's figures where it has them), and draws
labels expanded per heuristic per size as grouped bars with the paper's
bars beside ours (matplotlib when it is installed; otherwise the picture
is skipped and said so).
"""

import argparse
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
    p = os.path.join(d, f"{s}-{search}.json")
    return json.load(open(p)) if os.path.exists(p) else None


def table(d, search):
    rows = []
    head = ("| map (feasible / binding) | heuristic | labels | vs Manhattan | paper's cut | binding labels | "
            "search ms | heuristic ms | SPL | paper SPL |")
    rows.append(head)
    rows.append("|---" * (head.count("|") - 1) + "|")
    for s in SETS:
        rep = load(d, s, search)
        if rep is None:
            continue
        base = next((h for h in rep["results"] if h["heuristic"] == "manhattan"), None)
        for h in rep["results"]:
            f, b = h["feasible"], h["binding"]
            vs = ""
            if base and h is not base and base["feasible"]["nodes_explored_mean"] > 0:
                cut = 100 * (1 - f["nodes_explored_mean"] / base["feasible"]["nodes_explored_mean"])
                vs = f"{-cut:+.1f}%"
            # The paper's Riskmap2.0 row is beside both decodes of our model.
            key = (s, h["heuristic"].removesuffix("-argmax"))
            paper = PAPER.get(key) if search == "asd-paper" else None
            pcut = PAPER_CUT.get(key) if search == "asd-paper" else None
            rows.append(
                f"| {s} ({f['tasks']} / {b['tasks']}) | {h['heuristic']} | {f['nodes_explored_mean']:.2f} | {vs} | "
                f"{'-' + format(pcut, '.2f') + '%' if pcut else ''} | {b['nodes_explored_mean']:.2f} | "
                f"{f['search_ms_mean']:.3f} | {f['heuristic_ms_mean']:.3f} | {100 * f['spl']:.2f}% | "
                f"{format(100 * paper[2], '.2f') + '%' if paper else ''} |")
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
    a = p.parse_args()
    for search in ["asd-paper", "asd"]:
        print(f"\n--search {search} (ours beside the paper's Table I):\n")
        print(table(a.dir, search))
    print("\nStraight legs on the optimal routes (feasible tasks):\n")
    print(legs(a.dir))
    if a.png:
        picture(a.dir, a.png)


if __name__ == "__main__":
    sys.exit(main())
