#!/usr/bin/env python3
"""Does a city model help on wind-risk maps it was not trained on?

Reads the `riskplan eval --json-out` files that `make eval-general` writes
(`SET--MODEL.json`: Manhattan and Riskmap2.0 with `--model MODEL` on the
map set SET, `--search asd-paper`, feasible tasks) and prints one markdown
row per set: Manhattan's labels and, per model, the labels Riskmap2.0
saves against Manhattan and its SPL.

    python models/eval_general.py out/general [--sets sets.tsv]
"""
import argparse
import glob
import json
import os


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir")
    p.add_argument("--sets", help="TSV of set name and description, in table order (default: DIR/sets.tsv)")
    a = p.parse_args()
    sets_file = a.sets or os.path.join(a.dir, "sets.tsv")
    sets = [line.rstrip("\n").split("\t", 1) for line in open(sets_file) if line.strip()]
    runs = {}
    for f in glob.glob(os.path.join(a.dir, "*--*.json")):
        s, m = os.path.basename(f)[:-5].split("--", 1)
        runs.setdefault(s, {})[m] = json.load(open(f))
    models = sorted({m for r in runs.values() for m in r})
    head = "| map set | what differs from the city model's training maps | Manhattan labels |"
    head += "".join(f" {m}: labels, SPL |" for m in models)
    print(head)
    print("|" + "---|" * (3 + len(models)))
    for name, desc in sets:
        r = runs.get(name, {})
        if not r:
            continue
        man = None
        cells = []
        for m in models:
            d = r.get(m)
            if d is None:
                cells.append(" - |")
                continue
            by = {x["heuristic"]: x["feasible"] for x in d["results"]}
            man = by["manhattan"]["nodes_explored_mean"]
            rm = by["riskmap2"]
            cut = 100 * (1 - rm["nodes_explored_mean"] / man)
            saved = f"{cut:.1f}% fewer" if cut >= 0 else f"{-cut:.1f}% more"
            cells.append(f" {saved}, {100 * rm['spl']:.2f}% |")
        print(f"| {name} | {desc} | {man:.1f} |" + "".join(cells))


if __name__ == "__main__":
    main()
