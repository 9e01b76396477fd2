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
  (x, y) -> `memory` float32 [1, 257, d]. Run once per query.
- `riskmap-state.step.onnx`: `memory`, `risk`, `goal` and `label` float32
  [1, L, 3] (x, y, safety) -> `cost` float32 [1, L] (moves to the goal)
  and `feasible_logit` float32 [1, L] (> 0: a feasible route is left).
  Run once per batch of labels (all successors of one expansion).
- `riskmap-state.onnx`: both in one graph, `risk` [B, 4096], `goal`
  [B, 2], `label` [B, 3] -> `cost`, `feasible_logit` [B] (the paper's
  single-pass form; the planner uses the cached pair)."""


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
        "  constrained cost-to-go (-1: no feasible route).",
        "- **Architecture:** the cached variant. The map, cut into 4 x 4 patches, each embedded",
        "  by one linear layer plus 2-D sinusoidal positional encodings, and the goal token",
        f"  go through a transformer encoder (d_model {t['d_model']}, 4 heads, 3 layers, dropout 0)",
        "  once per query. The task token (linear embedding of the sinusoidal encoding of",
        "  the label's (x, y), its safety, the goal and the 7 x 7 risks around the label, the",
        "  last an addition) attends to that memory through 2 cross-attention blocks; a",
        "  linear head gives cost = Manhattan distance + 4 softplus(detour) and a feasibility",
        f"  logit. {t['params']:,} parameters. Loss: MSE on feasible labels + BCE on feasibility.",
        f"- **Training:** `{t.get('make', 'make train-state')}` ({t['epochs']} epochs): AdamW, one-cycle to lr"
        f" {t['lr']}, {t['maps_per_batch']} maps",
        f"  (all their labels) per step, seed {t['seed']}. {t['seconds']:.0f} s ({t['seconds'] / 60:.0f} min) on"
        f" {t['threads']} CPU threads.",
        "- **Validation** (100 unseen maps per size, 20 labels each; MSE over labels with a",
        "  feasible route, in moves squared):",
        "",
        "  | size | labels (feasible) | MSE | Manhattan's MSE | feasibility accuracy |",
        "  |---|---|---|---|---|",
    ]
    for s, v in sorted(last.items(), key=lambda kv: int(kv[0])):
        lines.append(f"  | {s} | {v['labels']} ({v['feasible']}) | {v['mse']:.3f} | {v['manhattan_mse']:.3f} |"
                     f" {100 * v['feasible_acc']:.1f}% |")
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
