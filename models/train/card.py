#!/usr/bin/env python3
"""Write a model card (`<stem>.md`) from what training recorded (`<stem>.train.json`).

    python models/train/card.py models/riskmap2-16 [--notes FILE.md]

The card gives the files, the inputs and outputs, the data and seeds, the
architecture, the training time and hardware and the validation metrics.
`--notes` appends a hand-written section (search measurements, caveats).
"""

import argparse
import json
import os

R2_IO = """- Inputs: `risk` float32 [B, {cells}] (row-major, row 0 north); `start`
  and `goal` int64 [B], as tokens `y * {n} + x`.
- Outputs: `classes` int64 [B, {cells}] (what the planner reads) and
  `logits` float32 [B, {cells}, {c}].
- Classes 0..{top} are heuristic values: a cell's Manhattan distance to the
  goal, plus {pen} when the cell is off the optimal route. Class {blk} is
  "blocked"."""

STATE_IO = """- `riskmap-state.encoder.onnx`: `risk` float32 [1, 4096] (the map padded
  with blocked cells to 64 x 64, row-major) and `goal` float32 [1, 2]
  (x, y) -> `memory` float32 [1, 2, 257, 2d]: the encoding projected to
  each of the step's 2 cross-attention blocks' keys and values. Run once
  per query.
- `riskmap-state.step.onnx`: `memory`, `risk`, `goal`, `label` float32
  [1, L, 3] (x, y, safety) and `bound` float32 [1, L] (each label's
  Lagrangian bound, which the planner computes: `state_bound` in
  `crates/core/src/heuristic/learned.rs`) -> `cost` float32 [1, L] (moves
  to the goal: the bound plus the model's correction) and
  `feasible_logit` float32 [1, L] (> 0: a feasible route is left). Run
  once per batch of labels (all successors of one expansion).
- `riskmap-state.onnx`: both in one graph, `risk` [B, 4096], `goal`
  [B, 2], `label` [B, 3], `bound` [B] -> `cost`, `feasible_logit` [B] (the
  paper's single-pass form; the planner uses the cached pair)."""


def size_of(path):
    return f"{os.path.getsize(path) / 1024:.0f} KB" if os.path.exists(path) else "missing"


def riskmap2(stem, t):
    n, c, name = t["size"], t["classes"], os.path.basename(stem)
    kind = "city" if "city" in name else "random"
    patch = t.get("patch", 1)
    tokens = (n // patch) ** 2
    default_make = f"make train-{'city' if kind == 'city' else 'riskmap2 SIZE=' + str(n)}" + (
        "" if t.get("train_maps", 1000) == 2000 else " R2MAPS=1000 R2ARGS=--epochs=" + str(t["epochs"]))
    make = t.get("make", default_make)
    init = f", fine-tuned from `{t['init']}`" if t.get("init") else ""
    lines = [
        f"# {name}: Riskmap2.0 for {n} x {n} {kind} maps",
        "",
        "`riskplan plan|eval --heuristic riskmap2` (and `focal`) runs this model through ONNX",
        "Runtime from Rust (`src/heuristic/learned.rs`); `tests/learned.rs` checks its output",
        "against the golden file.",
        "",
        f"- **File:** `{name}.onnx` ({size_of(stem + '.onnx')}, opset 17, dynamic batch axis).",
        R2_IO.format(cells=n * n, n=n, c=c, top=c - 2, pen=t.get("penalty", 4), blk=c - 1),
        f"- **Golden file:** `{name}.golden.json`, two validation inputs and their `classes`.",
        f"- **Data** (`{t.get('data', f'riskplan dataset riskmap2 --kind {kind} --size {n} --seed 1')}`, see `README.md`):",
        f"  training {t.get('train_maps', 1000)} maps of the `train` split x 130 feasible tasks"
        f" ({t.get('train_entries', 130000):,} entries);",
        "  validation 100 maps of the `val` split x 20 tasks (2,000 entries); epsilon 0.9.",
        "- **Seeds and splits:** training maps come from the dataset seeds above (`train` split; fine-tuning",
        "  rounds from fresh seeds), the checkpoint is the last epoch's (the `val` split only reports);",
        "  every choice of decoding (`riskmap2`'s off-route weight, 2) was made on the validation maps",
        "  of `make eval-val` (gen-maps seeds 7016, 7024, 7032, 7116); the README's Table I comes from the",
        "  test maps of `make eval-table` (seeds 8016, 8024, 8032, 8116), run once per model. Dataset maps",
        "  derive their seeds from (seed, split, index) by hashing, so no two sets share a map.",
        "- **Architecture:** the paper's: start and goal embedding tables and a linear",
        "  embedding of the risk, added per token, a transformer encoder",
        f"  (d_model {t['d_model']}, 4 heads, feed-forward {t.get('ff', 128)}, {t['layers']} layers, dropout 0) and a",
        f"  per-cell head; {t['params']:,} parameters. Additions, because they work:",
        "  - a learned positional embedding per token and embeddings of each token's",
        "    offset (dx, dy) to the start and to the goal (without position the encoder",
        "    cannot tell cells of equal risk apart);",
        "  - a structured head: a cell's label can only be m (its Manhattan distance),",
        "    m + penalty or blocked, so the head scores those three and places them at",
        "    their classes (all others score -30); `classes` is the argmax;",
    ]
    if patch > 1:
        lines.append(f"  - tokens of {patch} x {patch} cells ({tokens} tokens), the head predicting each cell,")
        lines.append("    so that the model trains on 2 CPU cores;")
    lines += [
        f"  - cross-entropy weighted {t.get('on_weight', 1)}x on on-route cells (about 6% of cells;",
        "    unweighted, the model calls nearly all of them off-route).",
        f"- **Training:** `{make}` ({t['epochs']} epochs{init}): AdamW, one-cycle schedule peaking at lr {t['lr']},"
        " weight decay",
        f"  0.01, batch {t['batch']}, seed {t['seed']}. {t['seconds']:.0f} s ({t['seconds'] / 60:.0f} min) on"
        f" {t['threads']} CPU threads ({t['device']}),",
        "  with other work on the same 2-core machine.",
        f"- **Validation:** cross-entropy {t['val_loss']:.3f}, cell accuracy {100 * t['val_cell_accuracy']:.1f}%,"
        f" on-route recall {100 * t.get('val_on_route_recall', 0):.1f}%.",
        f"- **Loss curve:** `{name}-loss.png`.",
    ]
    return "\n".join(lines)


def state(stem, t):
    name = os.path.basename(stem)
    last = t["history"][-1]["val"] if t["history"] else {}
    lines = [
        f"# {name}: Riskmap-state for maps up to 64 x 64",
        "",
        "`riskplan plan|eval --heuristic state` runs it through ONNX Runtime from Rust",
        "(`src/heuristic/learned.rs`); `tests/learned.rs` checks its output against the golden",
        "file through the cached encoding.",
        "",
        f"- **Files:** encoder {size_of(stem + '.encoder.onnx')}, step {size_of(stem + '.step.onnx')},"
        f" single graph {size_of(stem + '.onnx')} (opset 17).",
        STATE_IO,
        f"- **Golden file:** `{name}.golden.json`, one map, three labels, their `cost` and `feasible_logit`.",
        f"- **Data** (`{t.get('data', 'riskplan dataset state --sizes 16,64 --seed 1')}`): training"
        f" {t.get('train_maps', 8000) // 2:,} maps per size",
        f"  of the `train` split x 64 labels ({t.get('train_labels', 512000) // 2:,} labels per size); validation"
        " 100 maps per size",
        "  of the `val` split x 20 labels. One goal per map, safety U(0.9, 1), target the exact",
        "  constrained cost-to-go (-1: no feasible route), and each label's Lagrangian bound",
        "  (the exact distance tightened by its remaining budget: `lagrange`'s, what the model corrects).",
        f"  Seeds: maps of dataset seed {t['seed']}'s `train` split; the `val` split for the choices; the test",
        "  split (`--split test`, same seed) measured once, after training.",
        "- **Architecture:** the cached variant. The map, cut into 4 x 4 patches, each embedded",
        "  by one linear layer plus 2-D sinusoidal positional encodings, and the goal token",
        f"  go through a transformer encoder (d_model {t['d_model']}, 4 heads, 3 layers, dropout 0)",
        "  once per query. The task token (linear embedding of the sinusoidal encoding of",
        "  the label's (x, y), its safety, the goal and the 7 x 7 risks around the label, the",
        "  last an addition) and its known bound attend to that memory through 2 cross-attention",
        "  blocks; a linear head gives cost = the Lagrangian bound + 4 softplus(correction)",
        "  (TransPath's idea: learn what is hard, the correction to what is cheap to know) and a",
        f"  feasibility logit. {t['params']:,} parameters. Loss: MSE on feasible labels + BCE on feasibility.",
        f"- **Training:** `{t.get('make', 'make train-state')}` ({t['epochs']} epochs): AdamW, one-cycle to lr"
        f" {t['lr']}, {t['maps_per_batch']} maps",
        f"  (all their labels) per step, seed {t['seed']}. {t['seconds']:.0f} s ({t['seconds'] / 60:.0f} min) on"
        f" {t['threads']} CPU threads ({t.get('hardware', 'CPU')}).",
        "- **Error** (MSE over labels with a feasible route, in moves squared; the paper's: 1.742 at 16,",
        "  6.234 at 64). Validation: 100 maps per size of the `val` split, 20 labels each; test: the",
        "  `test` split, measured once after training:",
        "",
        "  | split | size | labels (feasible) | MSE | the bound's MSE | Manhattan's MSE | feasibility accuracy |",
        "  |---|---|---|---|---|---|---|",
    ]
    for split, res in (("validation", last), ("test", t.get("test") or {})):
        for s, v in sorted(res.items(), key=lambda kv: int(kv[0])):
            bound = f"{v['bound_mse']:.3f}" if "bound_mse" in v else ""
            lines.append(f"  | {split} | {s} | {v['labels']} ({v['feasible']}) | {v['mse']:.3f} | {bound} |"
                         f" {v['manhattan_mse']:.3f} | {100 * v['feasible_acc']:.1f}% |")
    lines += ["", f"- **Loss curve:** `{name}-loss.png`."]
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("stem")
    p.add_argument("--notes")
    a = p.parse_args()
    t = json.load(open(a.stem + ".train.json"))
    text = state(a.stem, t) if "pad" in t else riskmap2(a.stem, t)
    if a.notes and os.path.exists(a.notes):
        text += "\n\n" + open(a.notes).read().strip()
    with open(a.stem + ".md", "w") as f:
        f.write(text + "\n")
    print(f"wrote {a.stem}.md")


if __name__ == "__main__":
    main()
