#!/usr/bin/env python3
"""Train Riskmap2.0 (Xiang & Chen, section IV) on a riskplan .npz dataset.

Model: the start and goal tokens (y * N + x) are embedded by embedding
tables, each cell's risk by one linear layer; the three are added per cell,
then a transformer encoder and a per-cell linear head give a distribution
over heuristic classes, trained with cross-entropy; argmax decodes.

The paper drops positional embeddings. Without them the encoder is
permutation-equivariant over cells and every free cell with the same risk
gets the same output, so it cannot learn distances: we add a learned
positional embedding per cell (said so in the model card).

Checkpoints after every epoch (resumable with the same command), logs the
loss to CSV, draws the loss curve, and exports ONNX with a dynamic batch
axis: inputs `risk` float32 [B, N*N], `start` int64 [B], `goal` int64 [B];
outputs `logits` float32 [B, N*N, C] and `classes` int64 [B, N*N].
"""

import csv
import json
import os
import time

import numpy as np
import torch
from torch import nn

from common import base_parser, plot_loss


class Riskmap2(nn.Module):
    """Riskmap2.0 with two documented additions (see the model card).

    * Position: a learned embedding per token, plus embeddings of each
      token's offset (dx, dy) to the start and to the goal, so that the
      encoder can tell cells apart and relate them to the task.
    * Structured head (`head="structured"`): every label is a cell's
      Manhattan distance m to the goal, or m + penalty, or the blocked
      class, so the head scores just those three per cell and places the
      scores at classes m, m + penalty and C - 1 (every other class gets
      -30). The output is still a distribution over the paper's classes.
      `head="flat"` is the paper's plain per-cell linear head over C.

    With `patch` > 1, each token is a patch x patch square of cells (the
    risk values by a linear layer, the head predicting every cell of it),
    which keeps 24 x 24 and 32 x 32 maps trainable on a CPU.
    """

    def __init__(self, n, classes, penalty=4, d=64, heads=4, layers=2, ff=128, patch=1, head="structured"):
        super().__init__()
        assert n % patch == 0
        self.n, self.p, self.classes, self.penalty, self.kind = n, patch, classes, penalty, head
        t = n // patch
        self.t = t
        self.start = nn.Embedding(n * n, d)
        self.goal = nn.Embedding(n * n, d)
        self.risk = nn.Linear(patch * patch, d)
        self.pos = nn.Parameter(torch.randn(t * t, d) * 0.02)
        self.rel = nn.ModuleList([nn.Embedding(2 * t - 1, d) for _ in range(4)])
        layer = nn.TransformerEncoderLayer(d, heads, ff, dropout=0.0, batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        per_cell = 3 if head == "structured" else classes
        self.head = nn.Linear(d, patch * patch * per_cell)
        ty, tx = torch.meshgrid(torch.arange(t), torch.arange(t), indexing="ij")
        self.register_buffer("tx", tx.reshape(-1), persistent=False)
        self.register_buffer("ty", ty.reshape(-1), persistent=False)
        cy, cx = torch.meshgrid(torch.arange(n), torch.arange(n), indexing="ij")
        self.register_buffer("cx", cx.reshape(-1), persistent=False)
        self.register_buffer("cy", cy.reshape(-1), persistent=False)
        self.register_buffer("cls", torch.arange(classes), persistent=False)

    def to_tokens(self, risk):
        b, n, p, t = risk.shape[0], self.n, self.p, self.t
        return risk.reshape(b, t, p, t, p).permute(0, 1, 3, 2, 4).reshape(b, t * t, p * p)

    def from_tokens(self, h):
        b, n, p, t = h.shape[0], self.n, self.p, self.t
        k = h.shape[-1] // (p * p)
        return h.reshape(b, t, t, p, p, k).permute(0, 1, 3, 2, 4, 5).reshape(b, n * n, k)

    def forward(self, risk, start, goal):
        n, p, t = self.n, self.p, self.t
        sx, sy, gx, gy = start % n, start // n, goal % n, goal // n
        rel = [(self.tx.unsqueeze(0) - (sx // p).unsqueeze(1)), (self.ty.unsqueeze(0) - (sy // p).unsqueeze(1)),
               (self.tx.unsqueeze(0) - (gx // p).unsqueeze(1)), (self.ty.unsqueeze(0) - (gy // p).unsqueeze(1))]
        x = self.risk(self.to_tokens(risk)) + self.pos + self.start(start).unsqueeze(1) + self.goal(goal).unsqueeze(1)
        for emb, r in zip(self.rel, rel):
            x = x + emb(r + t - 1)
        h = self.from_tokens(self.head(self.encoder(x)))
        if self.kind == "structured":
            m = (self.cx.unsqueeze(0) - gx.unsqueeze(1)).abs() + (self.cy.unsqueeze(0) - gy.unsqueeze(1)).abs()
            on = (self.cls == m.unsqueeze(-1)).float()
            off = (self.cls == (m + self.penalty).unsqueeze(-1)).float()
            blk = (self.cls == self.classes - 1).float().expand_as(on)
            rest = 1.0 - on - off - blk
            logits = on * h[..., 0:1] + off * h[..., 1:2] + blk * h[..., 2:3] - 30.0 * rest
            # argmax over the three classes a cell can have (every other one
            # scores -30): decoded without the [B, N*N, C] tensor, so ONNX
            # Runtime prunes it when only `classes` is asked for.
            choice = h[..., :3].argmax(-1)
            classes = torch.where(choice == 0, m, torch.where(choice == 1, m + self.penalty,
                                                              torch.full_like(m, self.classes - 1)))
            return logits, classes
        return h, h.argmax(-1)


def weighted_ce(logits, y, goal, n, on_weight):
    """Cross-entropy with weight `on_weight` on cells whose label is "on the
    optimal route" (the Manhattan distance itself). They are about 6% of the
    cells; unweighted, the model calls nearly all of them off-route, which
    makes the heuristic no better than Manhattan plus a constant."""
    cells = torch.arange(n * n, device=y.device)
    m = (cells % n - (goal % n).unsqueeze(1)).abs() + (cells // n - (goal // n).unsqueeze(1)).abs()
    w = torch.where(y == m, on_weight, 1.0)
    ce = nn.functional.cross_entropy(logits.reshape(-1, logits.shape[-1]), y.reshape(-1), reduction="none")
    return (ce * w.reshape(-1)).sum() / w.sum()


def load(path):
    d = np.load(path)
    maps = torch.from_numpy(d["maps"].reshape(len(d["maps"]), -1))
    return dict(
        maps=maps,
        map_index=torch.from_numpy(d["map_index"].astype(np.int64)),
        start=torch.from_numpy(d["start"]),
        goal=torch.from_numpy(d["goal"]),
        labels=torch.from_numpy(d["labels"].astype(np.int64)),
        meta=[int(v) for v in d["meta"]],
    )


def batches(data, idx, bs):
    for k in range(0, len(idx), bs):
        b = idx[k:k + bs]
        yield data["maps"][data["map_index"][b]], data["start"][b], data["goal"][b], data["labels"][b]


def evaluate(model, data, bs=256):
    model.eval()
    correct = total = loss = on_total = on_right = 0.0
    n = model.n
    cells = torch.arange(n * n)
    with torch.no_grad():
        for risk, s, g, y in batches(data, torch.arange(len(data["start"])), bs):
            logits, pred = model(risk, s, g)
            loss += nn.functional.cross_entropy(logits.reshape(-1, logits.shape[-1]), y.reshape(-1), reduction="sum").item()
            correct += (pred == y).sum().item()
            total += y.numel()
            m = (cells % n - (g % n).unsqueeze(1)).abs() + (cells // n - (g // n).unsqueeze(1)).abs()
            on = y == m
            on_total += on.sum().item()
            on_right += (on & (pred == y)).sum().item()
    model.train()
    return loss / total, correct / total, on_right / max(on_total, 1)


def main():
    p = base_parser(__doc__, epochs=2)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--layers", type=int, default=2)
    p.add_argument("--ff", type=int, default=128, help="feed-forward width of each encoder layer")
    p.add_argument("--patch", type=int, default=0, help="cells per token side (default 1 up to 16 x 16, else 2)")
    p.add_argument("--head", choices=["structured", "flat"], default="structured")
    p.add_argument("--on-weight", type=float, default=5.0,
                   help="cross-entropy weight of cells on the optimal route (off-route cells: 1)")
    p.add_argument("--init", help="start from this checkpoint's weights (fine-tuning: fresh optimiser and schedule)")
    p.add_argument("--data", help="the dataset command, for the model card")
    p.add_argument("--make", help="the make target that trains this model, for the model card")
    a = p.parse_args()
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    dev = "cuda" if torch.cuda.is_available() else "cpu"
    train, val = load(a.train), load(a.val)
    a.train_entries, a.train_maps = train["start"], len(train["maps"])
    n, classes, penalty = train["meta"][0], train["meta"][1], train["meta"][3]
    a.patch = a.patch or (1 if n <= 16 else 2)
    model = Riskmap2(n, classes, penalty, d=a.d_model, layers=a.layers, ff=a.ff, patch=a.patch, head=a.head).to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=0.01)
    os.makedirs(a.work, exist_ok=True)
    name = os.path.basename(a.out)
    ckpt = os.path.join(a.work, f"{name}.pt")
    log_path = os.path.join(a.work, f"{name}-loss.csv")
    epoch0, step, seconds = 0, 0, 0.0
    if a.init and not os.path.exists(ckpt):
        model.load_state_dict(torch.load(a.init, map_location=dev)["model"])
        print(f"initialised from {a.init}", flush=True)
    if os.path.exists(ckpt):
        st = torch.load(ckpt, map_location=dev)
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        epoch0, step, seconds = st["epoch"], st["step"], st["seconds"]
        print(f"resumed from {ckpt} at epoch {epoch0}", flush=True)
    total_steps = a.epochs * ((len(train["start"]) + a.batch - 1) // a.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=total_steps, last_epoch=step - 1 if step else -1)
    g = torch.Generator().manual_seed(a.seed)
    for epoch in range(epoch0, a.epochs):
        t0 = time.time()
        perm = torch.randperm(len(train["start"]), generator=g)
        running = 0.0
        for k, (risk, s, gl, y) in enumerate(batches(train, perm, a.batch)):
            risk, s, gl, y = risk.to(dev), s.to(dev), gl.to(dev), y.to(dev)
            logits, _ = model(risk, s, gl)
            loss = weighted_ce(logits, y, gl, n, a.on_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            step += 1
            running += loss.item()
            if (k + 1) % 200 == 0:
                with open(log_path, "a", newline="") as f:
                    csv.writer(f).writerow([step, epoch, running / 200])
                print(f"epoch {epoch} step {step} loss {running / 200:.4f}", flush=True)
                running = 0.0
        seconds += time.time() - t0
        vloss, vacc, vrec = evaluate(model.cpu() if dev == "cpu" else model, val)
        with open(log_path, "a", newline="") as f:
            csv.writer(f).writerow([step, epoch, "val", vloss, vacc, vrec])
        print(f"epoch {epoch} done: val loss {vloss:.4f}, val cell accuracy {vacc:.4f}, "
              f"on-route recall {vrec:.4f}, {seconds:.0f} s", flush=True)
        torch.save(dict(model=model.state_dict(), opt=opt.state_dict(), epoch=epoch + 1, step=step, seconds=seconds,
                        val_loss=vloss, val_acc=vacc), ckpt)
    export(model.cpu().eval(), n, classes, a, seconds, log_path, val)


def export(model, n, classes, a, seconds, log_path, val):
    risk = val["maps"][val["map_index"][:2]]
    s, g = val["start"][:2], val["goal"][:2]
    onnx_path = a.out + ".onnx"
    torch.onnx.export(model, (risk, s, g), onnx_path, input_names=["risk", "start", "goal"],
                      output_names=["logits", "classes"],
                      dynamic_axes={"risk": {0: "batch"}, "start": {0: "batch"}, "goal": {0: "batch"},
                                    "logits": {0: "batch"}, "classes": {0: "batch"}},
                      opset_version=17, dynamo=False)
    with torch.no_grad():
        _, cls = model(risk, s, g)
    golden = dict(risk=risk.tolist(), start=s.tolist(), goal=g.tolist(), classes=cls.tolist())
    with open(a.out + ".golden.json", "w") as f:
        json.dump(golden, f)
    vloss, vacc, vrec = evaluate(model, val)
    plot_loss(log_path, 3, [(2, None)], a.out, ylabel="training loss (weighted cross-entropy)")
    with open(a.out + ".train.json", "w") as f:
        json.dump(dict(size=n, classes=classes, penalty=model.penalty, epochs=a.epochs, batch=a.batch, lr=a.lr, d_model=a.d_model,
                       layers=a.layers, ff=a.ff, patch=a.patch, head=a.head, on_weight=a.on_weight, seed=a.seed, seconds=seconds, threads=a.threads,
                       device="cuda" if torch.cuda.is_available() else "cpu",
                       val_loss=vloss, val_cell_accuracy=vacc, val_on_route_recall=vrec,
                       params=sum(p.numel() for p in model.parameters()),
                       train_entries=len(a.train_entries), train_maps=a.train_maps,
                       **{k: v for k, v in dict(init=a.init, data=a.data, make=a.make).items() if v}), f, indent=1)
    print(f"exported {onnx_path} ({os.path.getsize(onnx_path)} bytes), val accuracy {vacc:.4f}")


if __name__ == "__main__":
    main()
