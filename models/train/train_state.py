#!/usr/bin/env python3
"""Train Riskmap-state (Xiang & Chen, section IV) on a riskplan .npz dataset.

One model for every map size: maps are padded with blocked cells to P x P
(64). It predicts the constrained cost-to-go of one search label
(x, y, safety) towards the goal, and whether any feasible route is left.

Architecture, the cached variant of the issue (see the model card):

* Map encoder, once per query: the padded map is cut into 4 x 4 patches,
  each embedded by one linear layer, plus 2-D sinusoidal positional
  encodings; the goal (x, y), embedded by a linear layer over its
  sinusoidal encoding, is one more token. A transformer encoder mixes them
  into the memory [B, T, d].
* Step, once per batch of labels: the task token is a linear embedding of the label
  (the sinusoidal encoding of (x, y) and the safety), the goal and the
  risk of the 7 x 7 cells around the label (a documented addition), and
  the label's Lagrangian bound (the dataset's `bound`: the exact distance
  tightened by the label's remaining budget, cheap and known, which the
  planner computes the same way). It attends to the cached memory through
  cross-attention blocks, and a linear head on the task token gives the
  cost-to-go as that bound plus a learned non-negative correction (the
  model learns what is hard, not what is known), and a feasibility logit.
* Loss: MSE on the cost-to-go of feasible labels plus binary cross-entropy
  on feasibility (the dataset marks "no feasible route" with -1).

The exported encoder also projects the memory to each block's keys and
values (EncoderKV), so a step computes only its queries (StepKV: the same
weights and arithmetic, checked against the training graph before export).

The full variant (the paper's: map and task tokens in one encoder pass per
label) costs a full pass for every label, which the search cannot afford
on a CPU; `riskmap-state.onnx` is still exported as one file with the
whole computation, and the Rust planner runs the cached pair
`riskmap-state.encoder.onnx` + `riskmap-state.step.onnx`.

Checkpoints after every epoch (resumable with the same command), logs the
loss to CSV, draws the loss curve, exports ONNX with dynamic batch axes
and writes a golden file.
"""

import csv
import json
import math
import os
import time

import numpy as np
import torch
from torch import nn

from common import base_parser, hardware, plot_loss

PATCH = 4
WIN = 3  # the label sees cells within 3 in x and y: a 7 x 7 window


def sincos(v, dim, scale=64.0):
    """Sinusoidal encoding of positions v [..] into [.., dim]."""
    half = dim // 2
    freq = torch.exp(torch.arange(half, dtype=torch.float32) * (-math.log(1000.0) / half))
    a = v.unsqueeze(-1).float() * freq * (2 * math.pi / scale) * 8
    return torch.cat([a.sin(), a.cos()], -1)


def pos2d(x, y, dim):
    return torch.cat([sincos(x, dim // 2), sincos(y, dim // 2)], -1)


class Encoder(nn.Module):
    def __init__(self, p, d=64, heads=4, layers=3, ff=128):
        super().__init__()
        self.p, self.t = p, p // PATCH
        self.patch = nn.Linear(PATCH * PATCH, d)
        self.goal = nn.Linear(d, d)
        t = self.t
        ty, tx = torch.meshgrid(torch.arange(t), torch.arange(t), indexing="ij")
        self.register_buffer("pe", pos2d(tx.reshape(-1) * PATCH + PATCH / 2, ty.reshape(-1) * PATCH + PATCH / 2, d),
                             persistent=False)
        layer = nn.TransformerEncoderLayer(d, heads, ff, dropout=0.0, batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)

    def forward(self, risk, goal):
        """risk [B, P*P] (padded with 1), goal float [B, 2] (x, y) -> memory [B, T+1, d]."""
        b, p, t = risk.shape[0], self.p, self.t
        patches = risk.reshape(b, t, PATCH, t, PATCH).permute(0, 1, 3, 2, 4).reshape(b, t * t, PATCH * PATCH)
        x = self.patch(patches) + self.pe
        g = self.goal(pos2d(goal[:, 0], goal[:, 1], x.shape[-1])).unsqueeze(1)
        return self.encoder(torch.cat([g, x], 1))


class Block(nn.Module):
    """Pre-norm cross-attention block: the task tokens attend to the memory only (never to each other)."""

    def __init__(self, d, heads, ff):
        super().__init__()
        self.n1, self.n2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.att = nn.MultiheadAttention(d, heads, dropout=0.0, batch_first=True)
        self.ff = nn.Sequential(nn.Linear(d, ff), nn.ReLU(), nn.Linear(ff, d))

    def forward(self, x, memory):
        q = self.n1(x)
        x = x + self.att(q, memory, memory, need_weights=False)[0]
        return x + self.ff(self.n2(x))


class Step(nn.Module):
    def __init__(self, p, d=64, heads=4, layers=2, ff=128):
        super().__init__()
        self.p, self.d = p, d
        w = 2 * WIN + 1
        self.task = nn.Linear(2 * d + 3 + w * w, d)
        self.blocks = nn.ModuleList([Block(d, heads, ff) for _ in range(layers)])
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, 2)
        with torch.no_grad():
            self.head.bias[0] = -3.0  # start near the bound: 4 softplus(-3) = 0.19 moves
        dy, dx = torch.meshgrid(torch.arange(-WIN, WIN + 1), torch.arange(-WIN, WIN + 1), indexing="ij")
        self.register_buffer("win", (dy * (p + 2 * WIN) + dx).reshape(-1), persistent=False)

    def forward(self, memory, risk, goal, label, bound, attend=None):
        """memory [M, T+1, d], risk [M, P*P], goal [M, 2], label [M, L, 3] (x, y, safety), bound [M, L]
        -> cost [M, L], feasible logit [M, L]. `attend(i, block, h)`, when given, replaces
        block i on the memory (the export's projected memory)."""
        p, m, n = self.p, label.shape[0], label.shape[1]
        padded = nn.functional.pad(risk.reshape(m, p, p), (WIN, WIN, WIN, WIN), value=1.0).reshape(m, 1, -1)
        x, y = label[..., 0], label[..., 1]
        gx, gy = goal[:, 0:1].expand(m, n), goal[:, 1:2].expand(m, n)
        centre = ((y + WIN) * (p + 2 * WIN) + (x + WIN)).long()
        idx = centre.unsqueeze(-1) + self.win
        local = torch.gather(padded.expand(m, n, padded.shape[-1]), 2, idx)
        manhattan = (x - gx).abs() + (y - gy).abs()
        b = bound.clamp(min=0.0)
        known = torch.stack([b / 64.0, (b - manhattan) / 16.0], -1)
        tok = torch.cat([pos2d(x, y, self.d), pos2d(gx, gy, self.d), label[..., 2:3], known, local], -1)
        h = self.task(tok)
        for i, blk in enumerate(self.blocks):
            h = blk(h, memory) if attend is None else attend(i, blk, h)
        out = self.head(self.norm(h))
        cost = b + nn.functional.softplus(out[..., 0]) * 4.0
        return cost, out[..., 1]


def split_proj(att):
    """The query, key and value projections (weight, bias) of a MultiheadAttention."""
    d = att.embed_dim
    w, b = att.in_proj_weight, att.in_proj_bias
    return [(w[k * d:(k + 1) * d], b[k * d:(k + 1) * d]) for k in range(3)]


class EncoderKV(nn.Module):
    """The encoder as the planner runs it: the memory already projected to
    each block's keys and values, so a step projects only its queries."""

    def __init__(self, enc, step):
        super().__init__()
        self.enc, self.step = enc, step

    def forward(self, risk, goal):
        """-> memory [1, blocks, T+1, 2d]: per block, its keys then its values."""
        m = self.enc(risk, goal)
        kv = []
        for blk in self.step.blocks:
            _, (wk, bk), (wv, bv) = split_proj(blk.att)
            kv.append(torch.cat([m @ wk.T + bk, m @ wv.T + bv], -1))
        return torch.stack(kv, 1)


class StepKV(nn.Module):
    """`Step` on the projected memory of `EncoderKV`: the same arithmetic as
    nn.MultiheadAttention (checked against it before export)."""

    def __init__(self, step):
        super().__init__()
        self.step = step

    def forward(self, memory, risk, goal, label, bound):
        st = self.step
        heads = st.blocks[0].att.num_heads
        d = st.d
        dh = d // heads

        def attend(blk, x, kv):
            (wq, bq), _, _ = split_proj(blk.att)
            m, n, t = x.shape[0], x.shape[1], kv.shape[1]
            q = (blk.n1(x) @ wq.T + bq).reshape(m, n, heads, dh).transpose(1, 2)
            k = kv[..., :d].reshape(m, t, heads, dh).transpose(1, 2)
            v = kv[..., d:].reshape(m, t, heads, dh).transpose(1, 2)
            w = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(dh), -1)
            o = (w @ v).transpose(1, 2).reshape(m, n, d)
            x = x + blk.att.out_proj(o)
            return x + blk.ff(blk.n2(x))

        return st.forward(None, risk, goal, label, bound, attend=lambda i, blk, h: attend(blk, h, memory[:, i]))


class Full(nn.Module):
    """Both parts in one graph, one map per label (the single-file export)."""

    def __init__(self, enc, step):
        super().__init__()
        self.enc, self.step = enc, step

    def forward(self, risk, goal, label, bound):
        cost, logit = self.step(self.enc(risk, goal), risk, goal, label.unsqueeze(1), bound.unsqueeze(1))
        return cost[:, 0], logit[:, 0]


def load(path):
    d = np.load(path)
    m = len(d["maps"])
    return dict(
        maps=torch.from_numpy(d["maps"].reshape(m, -1)),
        size=torch.from_numpy(d["map_size"].astype(np.int64)),
        map_index=torch.from_numpy(d["map_index"].astype(np.int64)),
        label=torch.from_numpy(np.stack([d["x"], d["y"], d["safety"]], 1).astype(np.float32)),
        goal=torch.from_numpy(np.stack([d["goal_x"], d["goal_y"]], 1).astype(np.float32)),
        target=torch.from_numpy(d["target"].astype(np.float32)),
        bound=torch.from_numpy(d["bound"].astype(np.float32)),
        pad=d["maps"].shape[1],
    )


def map_groups(data):
    """Entry indices per map (each map has one goal)."""
    order = torch.argsort(data["map_index"], stable=True)
    counts = torch.bincount(data["map_index"], minlength=len(data["maps"]))
    return list(torch.split(order, counts.tolist()))


def run(enc, step, data, groups, maps):
    """Encode each of `maps` once and evaluate all of their labels (equal counts per map)."""
    risk = data["maps"][maps]
    idx = torch.stack([groups[m] for m in maps.tolist()])
    memory = enc(risk, data["goal"][idx[:, 0]])
    cost, logit = step(memory, risk, data["goal"][idx[:, 0]], data["label"][idx], data["bound"][idx])
    return idx.reshape(-1), cost.reshape(-1), logit.reshape(-1)


def losses(cost, logit, target):
    feas = target >= 0
    mse = ((cost - target)[feas] ** 2).mean() if feas.any() else cost.sum() * 0
    bce = nn.functional.binary_cross_entropy_with_logits(logit, feas.float())
    return mse, bce


def evaluate(enc, step, data, groups, bs=32):
    enc.eval()
    step.eval()
    sizes = data["size"]
    out = {}
    with torch.no_grad():
        costs, logits, ents = [], [], []
        for k in range(0, len(groups), bs):
            e, c, lg = run(enc, step, data, groups, torch.arange(k, min(k + bs, len(groups))))
            ents.append(e)
            costs.append(c)
            logits.append(lg)
        e, c, lg = torch.cat(ents), torch.cat(costs), torch.cat(logits)
        t = data["target"][e]
        sz = sizes[data["map_index"][e]]
        lab = data["label"][e]
        g = data["goal"][e]
        man = (lab[:, 0] - g[:, 0]).abs() + (lab[:, 1] - g[:, 1]).abs()
        bnd = data["bound"][e].clamp(min=0.0)
        for s in sorted(set(sizes.tolist())):
            m = sz == s
            f = m & (t >= 0)
            out[int(s)] = dict(mse=((c - t)[f] ** 2).mean().item(), manhattan_mse=((man - t)[f] ** 2).mean().item(),
                               bound_mse=((bnd - t)[f] ** 2).mean().item(),
                               feasible_acc=((lg > 0) == (t >= 0))[m].float().mean().item(),
                               labels=int(m.sum()), feasible=int(f.sum()))
    enc.train()
    step.train()
    return out


def main():
    p = base_parser(__doc__, out_default="models/riskmap-state", epochs=8)
    p.add_argument("--maps-per-batch", type=int, default=16)
    p.add_argument("--data", help="the dataset command, for the model card")
    p.add_argument("--make", help="the make target that trains this model, for the model card")
    p.add_argument("--test", help="the test split (.npz), measured once after training, for the model card")
    a = p.parse_args()
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    train, val = load(a.train), load(a.val)
    pad = train["pad"]
    enc, step = Encoder(pad, d=a.d_model), Step(pad, d=a.d_model)
    params = list(enc.parameters()) + list(step.parameters())
    opt = torch.optim.AdamW(params, lr=a.lr, weight_decay=0.01)
    os.makedirs(a.work, exist_ok=True)
    name = os.path.basename(a.out)
    ckpt = os.path.join(a.work, f"{name}.pt")
    log_path = os.path.join(a.work, f"{name}-loss.csv")
    tg, vg = map_groups(train), map_groups(val)
    steps_per_epoch = (len(tg) + a.maps_per_batch - 1) // a.maps_per_batch
    epoch0, stepn, seconds, history = 0, 0, 0.0, []
    if os.path.exists(ckpt):
        st = torch.load(ckpt)
        enc.load_state_dict(st["enc"])
        step.load_state_dict(st["step"])
        opt.load_state_dict(st["opt"])
        epoch0, stepn, seconds, history = st["epoch"], st["stepn"], st["seconds"], st["history"]
        print(f"resumed from {ckpt} at epoch {epoch0}", flush=True)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=a.epochs * steps_per_epoch,
                                                last_epoch=stepn - 1 if stepn else -1)
    gen = torch.Generator().manual_seed(a.seed)
    for epoch in range(epoch0, a.epochs):
        t0 = time.time()
        perm = torch.randperm(len(tg), generator=gen)
        run_mse = run_bce = 0.0
        for k in range(steps_per_epoch):
            maps = perm[k * a.maps_per_batch:(k + 1) * a.maps_per_batch]
            e, cost, logit = run(enc, step, train, tg, maps)
            mse, bce = losses(cost, logit, train["target"][e])
            loss = mse + bce
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(params, 1.0)
            opt.step()
            sched.step()
            stepn += 1
            run_mse += mse.item()
            run_bce += bce.item()
            if (k + 1) % 50 == 0:
                with open(log_path, "a", newline="") as f:
                    csv.writer(f).writerow([stepn, epoch, run_mse / 50, run_bce / 50])
                print(f"epoch {epoch} step {stepn} mse {run_mse / 50:.3f} bce {run_bce / 50:.3f}", flush=True)
                run_mse = run_bce = 0.0
        seconds += time.time() - t0
        ev = evaluate(enc, step, val, vg)
        history.append(dict(epoch=epoch + 1, seconds=seconds, val=ev))
        print(f"epoch {epoch} done, {seconds:.0f} s: {json.dumps(ev)}", flush=True)
        torch.save(dict(enc=enc.state_dict(), step=step.state_dict(), opt=opt.state_dict(), epoch=epoch + 1,
                        stepn=stepn, seconds=seconds, history=history), ckpt)
    a.train_maps, a.train_labels = len(train["maps"]), len(train["target"])
    a.test_result = None
    if a.test:
        test = load(a.test)
        a.test_result = evaluate(enc, step, test, map_groups(test))
        print(f"test: {json.dumps(a.test_result)}", flush=True)
    export(enc.eval(), step.eval(), val, a, seconds, history, log_path)


def export(enc, step, val, a, seconds, history, log_path):
    i = torch.tensor([0, 1, 2])
    risk = val["maps"][val["map_index"][i][:1]]
    goal = val["goal"][i]
    label = val["label"][i]
    bound = val["bound"][i]
    dyn = {"batch": {0: "batch"}}
    enc_kv, step_kv = EncoderKV(enc, step).eval(), StepKV(step).eval()
    torch.onnx.export(enc_kv, (risk, goal[:1]), a.out + ".encoder.onnx", input_names=["risk", "goal"],
                      output_names=["memory"], dynamic_axes={"risk": {0: "maps"}, "goal": {0: "maps"},
                                                             "memory": {0: "maps"}},
                      opset_version=17, dynamo=False)
    with torch.no_grad():
        memory = enc_kv(risk, goal[:1])
        cost, logit = step_kv(memory, risk, goal[:1], label.unsqueeze(0), bound.unsqueeze(0))
        want, _ = step(enc(risk, goal[:1]), risk, goal[:1], label.unsqueeze(0), bound.unsqueeze(0))
        assert torch.allclose(cost, want, atol=1e-4), (cost, want)
    lab = {1: "labels"}
    torch.onnx.export(step_kv, (memory, risk, goal[:1], label.unsqueeze(0), bound.unsqueeze(0)), a.out + ".step.onnx",
                      input_names=["memory", "risk", "goal", "label", "bound"],
                      output_names=["cost", "feasible_logit"],
                      dynamic_axes={"label": lab, "bound": lab, "cost": lab, "feasible_logit": lab},
                      opset_version=17, dynamo=False)
    full = Full(enc, step).eval()
    torch.onnx.export(full, (risk.expand(3, -1), goal, label, bound), a.out + ".onnx",
                      input_names=["risk", "goal", "label", "bound"], output_names=["cost", "feasible_logit"],
                      dynamic_axes={"risk": dyn["batch"], "goal": dyn["batch"], "label": dyn["batch"],
                                    "bound": dyn["batch"],
                                    "cost": dyn["batch"], "feasible_logit": dyn["batch"]},
                      opset_version=17, dynamo=False)
    with open(a.out + ".golden.json", "w") as f:
        json.dump(dict(pad=int(val["pad"]), risk=risk[0].tolist(), goal=goal[0].tolist(), labels=label.tolist(),
                       bound=bound.tolist(), cost=cost[0].tolist(), feasible_logit=logit[0].tolist()), f)
    plot_loss(log_path, 4, [(2, "MSE (feasible)"), (3, "feasibility BCE")], a.out, log=True)
    with open(a.out + ".train.json", "w") as f:
        json.dump(dict(pad=int(val["pad"]), epochs=a.epochs, maps_per_batch=a.maps_per_batch, lr=a.lr,
                       d_model=a.d_model, seed=a.seed, seconds=seconds, threads=a.threads,
                       params=sum(p.numel() for p in list(enc.parameters()) + list(step.parameters())),
                       train_maps=a.train_maps, train_labels=a.train_labels, test=a.test_result,
                       hardware=hardware(a.threads),
                       **{k: v for k, v in dict(data=a.data, make=a.make).items() if v}, history=history), f, indent=1)
    for s in (".encoder.onnx", ".step.onnx", ".onnx"):
        print(f"exported {a.out + s} ({os.path.getsize(a.out + s)} bytes)")


if __name__ == "__main__":
    main()
