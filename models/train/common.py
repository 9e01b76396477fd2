"""What the training scripts share: their common flags, the loss-curve picture and the hardware line of a card."""

import argparse
import csv
import os


def base_parser(doc, out_default=None, epochs=2):
    """The flags every training script takes; each script adds its own."""
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--train", required=True)
    p.add_argument("--val", required=True)
    if out_default is None:
        p.add_argument("--out", required=True, help="model stem, e.g. models/riskmap2-16")
    else:
        p.add_argument("--out", default=out_default, help="model stem")
    p.add_argument("--work", default="out/train", help="checkpoints and logs")
    p.add_argument("--epochs", type=int, default=epochs)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--d-model", type=int, default=64)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    return p


def plot_loss(log_path, width, series, stem, ylabel=None, log=False):
    """Draws `<stem>-loss.png` from the training rows (those with `width`
    columns: step, epoch, values...) of the CSV log; `series` is a list of
    (column, label). The curve is a convenience: failures are printed."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        rows = [r for r in csv.reader(open(log_path)) if len(r) == width]
        plt.figure(figsize=(6, 3.5))
        draw = plt.semilogy if log else plt.plot
        for col, label in series:
            draw([int(r[0]) for r in rows], [float(r[col]) for r in rows], label=label)
        plt.xlabel("step")
        if ylabel:
            plt.ylabel(ylabel)
        if len(series) > 1:
            plt.legend()
        plt.title(os.path.basename(stem))
        plt.tight_layout()
        plt.savefig(stem + "-loss.png", dpi=80)
    except Exception as e:
        print("no loss curve:", e)


def hardware(threads):
    """Where a model was trained, for its card: the CPU (and threads used) or the GPU."""
    import platform
    try:
        import torch
        if torch.cuda.is_available():
            return f"GPU: {torch.cuda.get_device_name(0)}"
    except ImportError:
        pass
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"CPU: {cpu}, {threads} thread(s) of {os.cpu_count()}"
