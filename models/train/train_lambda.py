#!/usr/bin/env python3
"""Train the Lagrangian multiplier model (`models/lagrange-lambda.onnx`).

The `lagrange-learned` heuristic (and `focal`) bounds a label's cost-to-go
by max(d(v), D_lambda(v) - lambda * remaining budget) with one multiplier
per query. Any lambda >= 0 keeps the bound admissible; a good one makes it
tight. This script learns which one to use from the query's features
(`riskplan eval --per-task` writes them, `query_features` in
src/heuristic/lagrange.rs):

1. maps: `riskplan gen-maps` training sets (seeds apart from every eval
   and bundled set): random 32, 64 and 128 (thirds) and city 16;
2. for each multiplier in LAMBDAS, `riskplan eval --heuristic lagrange
   --lambdas L --per-task` on sampled tasks: the labels each query expands;
3. a softmax over LAMBDAS, linear in the standardised features, trained by
   gradient descent (numpy) to minimise the expected labels relative to
   the best multiplier of each task, on the queries the set-up did not
   settle;
4. export as ONNX (standardise, MatMul, Add, ArgMax, Gather): input
   `features` float32 [1, 6], output `lambda` float32 [1].

    python3 models/train/train_lambda.py --bin target/release/riskplan --work out/lambda --out models/lagrange-lambda

Every step caches its output under --work; delete it to start again.
"""

import argparse
import glob
import json
import os
import subprocess
import time

import numpy as np

LAMBDAS = [10.0, 30.0, 60.0, 95.0, 150.0, 285.0, 500.0, 950.0, 2000.0, 5000.0]
SETS = [  # name, gen-maps arguments, tasks
    ("random32", ["--kind", "random", "--size", "32", "--count", "200", "--seed", "7032"], 20000),
    ("random64", ["--kind", "random", "--size", "64", "--count", "100", "--seed", "7064"], 12000),
    ("random128", ["--kind", "random", "--size", "128", "--count", "40", "--seed", "7128"], 5000),
    ("city16", ["--kind", "city", "--size", "16", "--count", "200", "--seed", "7116"], 12000),
]


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def data(binary, work):
    rows = []
    for name, gen, tasks in SETS:
        maps = os.path.join(work, name)
        if not os.path.isdir(maps):
            run([binary, "gen-maps", *gen, "--out", maps])
        per_lambda = []
        for lam in LAMBDAS:
            out = os.path.join(work, f"{name}-{lam:g}.jsonl")
            if not os.path.exists(out):
                t0 = time.time()
                run([binary, "eval", "--maps", os.path.join(maps, "*.json"), "--tasks", str(tasks), "--seed", "2",
                     "--heuristic", "lagrange", "--lambdas", f"{lam:g}", "--per-task", out + ".tmp"])
                os.replace(out + ".tmp", out)
                print(f"{name} lambda {lam:g}: {time.time() - t0:.0f} s", flush=True)
            per_lambda.append([json.loads(l) for l in open(out)])
        for k in range(len(per_lambda[0])):
            labels = [p[k]["labels_expanded"] for p in per_lambda]
            if max(labels) == 0:
                continue  # settled in set-up: the model never runs
            rows.append((name, per_lambda[0][k]["query_features"], labels))
    return rows


def train(rows, epochs=3000, lr=0.05, seed=1):
    x = np.array([r[1] for r in rows], dtype=np.float64)
    cost = np.array([r[2] for r in rows], dtype=np.float64)
    rel = cost / np.maximum(cost.min(axis=1, keepdims=True), 1.0)
    mu, sd = x.mean(0), x.std(0) + 1e-6
    z = (x - mu) / sd
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(z))
    val, tr = idx[: len(idx) // 5], idx[len(idx) // 5:]
    w = np.zeros((z.shape[1], len(LAMBDAS)))
    b = np.zeros(len(LAMBDAS))
    # Start from the best single multiplier.
    b[np.argmin(rel[tr].mean(0))] = 1.0
    for _ in range(epochs):
        logits = z[tr] @ w + b
        p = np.exp(logits - logits.max(1, keepdims=True))
        p /= p.sum(1, keepdims=True)
        expected = (p * rel[tr]).sum(1, keepdims=True)
        g = p * (rel[tr] - expected) / len(tr)  # d mean(expected) / d logits
        w -= lr * z[tr].T @ g
        b -= lr * g.sum(0)
    pick = lambda ids: np.argmax(z[ids] @ w + b, axis=1)
    report = {}
    for part, ids in [("train", tr), ("val", val)]:
        chosen = cost[ids, pick(ids)]
        report[part] = dict(
            queries=int(len(ids)),
            labels_model=float(chosen.mean()),
            labels_best_single=float(cost[ids].mean(0).min()),
            best_single_lambda=LAMBDAS[int(cost[ids].mean(0).argmin())],
            labels_oracle=float(cost[ids].min(1).mean()),
        )
    return mu, sd, w, b, report


def export(mu, sd, w, b, path):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    f32 = lambda a, n: numpy_helper.from_array(np.asarray(a, dtype=np.float32), n)
    nodes = [
        helper.make_node("Sub", ["features", "mu"], ["c"]),
        helper.make_node("Div", ["c", "sd"], ["z"]),
        helper.make_node("MatMul", ["z", "w"], ["zw"]),
        helper.make_node("Add", ["zw", "b"], ["logits"]),
        helper.make_node("ArgMax", ["logits"], ["k"], axis=1, keepdims=0),
        helper.make_node("Gather", ["lambdas", "k"], ["lambda"], axis=0),
    ]
    graph = helper.make_graph(
        nodes, "lagrange_lambda",
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, len(mu)])],
        [helper.make_tensor_value_info("lambda", TensorProto.FLOAT, [1])],
        [f32(mu, "mu"), f32(sd, "sd"), f32(w, "w"), f32(b, "b"), f32(LAMBDAS, "lambdas")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="riskplan")
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, path)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bin", default="target/release/riskplan")
    p.add_argument("--work", default="out/lambda")
    p.add_argument("--out", default="models/lagrange-lambda")
    a = p.parse_args()
    os.makedirs(a.work, exist_ok=True)
    t0 = time.time()
    rows = data(a.bin, a.work)
    t1 = time.time()
    mu, sd, w, b, report = train(rows)
    export(mu, sd, w, b, a.out + ".onnx")
    # Golden file: a few validation queries and the multiplier the model gives.
    golden = [dict(features=r[1], **{"lambda": LAMBDAS[int(np.argmax(((np.array(r[1]) - mu) / sd) @ w + b))]})
              for r in rows[:: max(1, len(rows) // 8)][:8]]
    json.dump(golden, open(a.out + ".golden.json", "w"), indent=1)
    meta = dict(lambdas=LAMBDAS, sets=[s[0] for s in SETS], queries=len(rows), data_seconds=t1 - t0,
                train_seconds=time.time() - t1, report=report,
                per_set={name: int(sum(1 for r in rows if r[0] == name)) for name, _, _ in SETS})
    json.dump(meta, open(a.out + ".train.json", "w"), indent=1)
    print(json.dumps(meta, indent=1))


if __name__ == "__main__":
    main()
