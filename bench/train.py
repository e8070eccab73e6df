"""Training throughput: optimiser steps per second of ``spinal-hw train`` on this machine.

Usage: ``.venv/bin/python bench/train.py [--config CFG] [--dataset DIR] [--steps 200]
[--qat] [--json OUT]``. Runs :func:`neurovla_host.train.train` itself (float or QAT) on the
shipped sample for ``--steps`` steps, with the data preparation (video decoding and the frozen
cortex, reported apart) and the checkpoint at the end off the clock, and prints a JSON
record; docs/results.md quotes it.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import tempfile
import time
from pathlib import Path

import torch
from _record import emit

from neurovla_host.mapping import PolicyDataset
from neurovla_host.policy import build_policy
from neurovla_host.replay import prepare_data
from neurovla_host.train import train
from spinal_hw.config import load_config

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "spinal_hw" / "configs" / "compact.yaml"))
    parser.add_argument("--dataset", default=str(ROOT / "spinal_hw" / "data" / "sample"))
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--qat", action="store_true")
    parser.add_argument("--json", default=None, help="also write the record here")
    args = parser.parse_args()
    config = load_config(args.config)
    # No checkpoint until the last step: the clock measures steps, not disk writes.
    config = dataclasses.replace(config, train=dataclasses.replace(
        config.train, steps=args.steps, checkpoint_every=args.steps, qat=args.qat))
    torch.set_num_threads(config.train.threads)
    dataset = PolicyDataset(args.dataset)
    policy = build_policy(config)
    episodes = [e.index for e in dataset.dataset.episodes]
    train_eps = episodes[:len(episodes) - config.train.holdout_episodes]
    t0 = time.perf_counter()
    data = prepare_data(policy, dataset, train_eps, config)
    prepare_s = time.perf_counter() - t0
    stamps: list[float] = []
    with tempfile.TemporaryDirectory() as out:
        summary = train(config, dataset, out, progress=False, data=(data, None),
                        on_step=lambda step, loss: stamps.append(time.perf_counter()))
    # From the end of the first step (warm-up: allocator, first autograd graph) to the last.
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    emit({"benchmark": "train", "config": args.config, "qat": args.qat,
          "batch_size": config.train.batch_size, "steps": args.steps,
          "threads": config.train.threads, "samples": len(data.samples),
          "steps_per_s": round(rate, 2), "samples_per_s": round(rate * config.train.batch_size),
          "prepare_s": round(prepare_s, 2), "loss_first": summary["loss_first"],
          "loss_last": summary["loss_last"], "machine": platform.machine(),
          "torch": torch.__version__}, args.json)


if __name__ == "__main__":
    main()
