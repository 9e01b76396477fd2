#!/usr/bin/env python3
"""Calibrate a trained Riskmap2.0 model's decision threshold on held-out maps.

The structured head scores three classes per cell (on the route, off it,
blocked) and argmax decodes. Training weights on-route cells (`--on-weight`),
which moves the point where "on" wins; this script adds a constant
`on_bias` to the on-route score before the argmax, tries each value of
`--biases` on validation maps that no training or eval set uses (made by
`riskplan gen-maps` with `--val-seed`), and keeps the one that cuts the most
labels against Manhattan (`riskplan eval --search asd-paper`, feasible
tasks) if it beats no bias by at least `--min-gain` points while losing at
most `--max-spl-loss` points of SPL; otherwise the bias stays 0.

It then exports `<out>.onnx` and `<out>.golden.json` with that bias, and
records the trial table in `<out>.train.json` (`on_bias`, `calibration`),
which the model card shows. The eval maps of `make eval-table` are never
looked at.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import torch

sys.path.insert(0, os.path.dirname(__file__))
from train_riskmap2 import Riskmap2, load  # noqa: E402


def build(card, ckpt):
    c = json.load(open(card))
    m = Riskmap2(c["size"], c["classes"], c["penalty"], d=c["d_model"], layers=c["layers"], ff=c["ff"],
                 patch=c["patch"], head=c["head"])
    m.load_state_dict(torch.load(ckpt, map_location="cpu")["model"])
    return m.eval(), c


def export(model, path, val):
    risk = val["maps"][val["map_index"][:2]]
    s, g = val["start"][:2], val["goal"][:2]
    torch.onnx.export(model, (risk, s, g), path, input_names=["risk", "start", "goal"],
                      output_names=["logits", "classes"],
                      dynamic_axes={k: {0: "batch"} for k in ["risk", "start", "goal", "logits", "classes"]},
                      opset_version=17, dynamo=False)
    return risk, s, g


def trial(bin_, maps, model_path, tasks):
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        subprocess.run([bin_, "eval", "--maps", maps, "--tasks", str(tasks), "--seed", "1",
                        "--heuristic", "manhattan,riskmap2", "--search", "asd-paper", "--model", model_path,
                        "--json-out", f.name], check=True, stdout=subprocess.DEVNULL)
        res = {r["heuristic"]: r["feasible"] for r in json.load(open(f.name))["results"]}
    cut = 100.0 * (1.0 - res["riskmap2"]["nodes_explored_mean"] / res["manhattan"]["nodes_explored_mean"])
    return dict(labels_cut_pct=round(cut, 2), spl_pct=round(100.0 * res["riskmap2"]["spl"], 2))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", required=True, help="the training checkpoint (out/train/NAME.pt)")
    p.add_argument("--out", required=True, help="model stem, e.g. models/riskmap2-16 (its .train.json is read)")
    p.add_argument("--val", required=True, help="the validation .npz (for the golden file's inputs)")
    p.add_argument("--kind", default="random", choices=["random", "city"])
    p.add_argument("--val-seed", type=int, required=True, help="gen-maps seed of the validation maps")
    p.add_argument("--biases", default="-1,-0.75,-0.5,-0.25,0,0.5,1")
    p.add_argument("--min-gain", type=float, default=1.0)
    p.add_argument("--max-spl-loss", type=float, default=0.1)
    p.add_argument("--bin", default="target/release/riskplan")
    p.add_argument("--work", default="out/calibrate")
    a = p.parse_args()
    model, card = build(a.out + ".train.json", a.ckpt)
    n = card["size"]
    os.makedirs(a.work, exist_ok=True)
    name = os.path.basename(a.out)
    maps_dir = os.path.join(a.work, f"{name}-maps")
    if not os.path.isdir(maps_dir):
        subprocess.run([a.bin, "gen-maps", "--kind", a.kind, "--size", str(n), "--count", "100", "--seed", str(a.val_seed),
                        "--out", maps_dir], check=True, stdout=subprocess.DEVNULL)
    val = load(a.val)
    table = []
    for b in [float(x) for x in a.biases.split(",")]:
        model.on_bias.fill_(b)
        path = os.path.join(a.work, f"{name}-b{b}.onnx")
        export(model, path, val)
        row = dict(on_bias=b, **trial(a.bin, os.path.join(maps_dir, "*.json"), path, 1000))
        print(json.dumps(row), flush=True)
        table.append(row)
    base = next(r for r in table if r["on_bias"] == 0.0)
    ok = [r for r in table if r["labels_cut_pct"] >= base["labels_cut_pct"] + a.min_gain
          and r["spl_pct"] >= base["spl_pct"] - a.max_spl_loss]
    best = max(ok, key=lambda r: r["labels_cut_pct"]) if ok else base
    model.on_bias.fill_(best["on_bias"])
    risk, s, g = export(model, a.out + ".onnx", val)
    with torch.no_grad():
        _, cls = model(risk, s, g)
    with open(a.out + ".golden.json", "w") as f:
        json.dump(dict(risk=risk.tolist(), start=s.tolist(), goal=g.tolist(), classes=cls.tolist()), f)
    card["on_bias"] = best["on_bias"]
    card["calibration"] = dict(maps=f"riskplan gen-maps --kind {a.kind} --size {n} --count 100 --seed {a.val_seed}",
                               tasks=1000, rule=f"most labels cut, at least {a.min_gain} points over no bias, "
                                                f"SPL at most {a.max_spl_loss} points below it", trials=table,
                               make="make calibrate-riskmap2")
    with open(a.out + ".train.json", "w") as f:
        json.dump(card, f, indent=1)
    print(f"on_bias {best['on_bias']}: {best['labels_cut_pct']}% fewer labels than Manhattan at SPL "
          f"{best['spl_pct']}% on the validation maps; exported {a.out}.onnx")


if __name__ == "__main__":
    main()
