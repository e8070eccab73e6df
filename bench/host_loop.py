"""Host-loop benchmark: control steps per second of the whole policy with each accelerator
backend on the compact config, and where the time goes.

Usage: ``.venv/bin/python bench/host_loop.py [--steps 200] [--json OUT]``.

The default policy (``spinal_hw/policies/compact.pt``) runs on episode 0 of ``--dataset`` (default:
the shipped sample),
quantised on its own latents (off the clock). Each backend is started off the clock (the
Verilator and Icarus builds, the simulator process), then the runtime runs its steps: the
cortex every ``runtime.cortex_every`` steps, the cerebellum and two refinement passes on the
accelerator every step, no reference checks. The split: cortex, cerebellum (with the
refinement write-back), accelerator (waiting on the queue: simulation plus the session's
file and socket traffic), and the rest of the loop (Python glue).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from _record import emit

from neurovla_host.accelerators import ACCELERATORS, make_accelerator
from neurovla_host.cosim import calibrate
from neurovla_host.mapping import PolicyDataset
from neurovla_host.policy import load_policy
from neurovla_host.replay import DatasetWriteBack, load_episodes
from neurovla_host.runtime import PolicyRuntime
from quantize.flow import quantize_to_directory
from spinal_hw.cli import DEFAULT_CONFIG, DEFAULT_DATASET, DEFAULT_POLICY
from spinal_hw.config import load_config

# The slow simulators get fewer steps: the Amaranth simulator runs Python every cycle.
STEP_SHARE = {"amaranth": 0.02, "icarus": 0.1}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--backends", default=",".join(ACCELERATORS))
    ap.add_argument("--dataset", default=str(DEFAULT_DATASET))
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    config = load_config(DEFAULT_CONFIG)
    policy = load_policy(DEFAULT_POLICY, config)
    dataset = PolicyDataset(args.dataset)
    work = Path(tempfile.mkdtemp(prefix="bench-host-"))
    (episode,) = load_episodes(dataset, [0], policy, config, args.steps)
    cal = calibrate(policy, config, dataset, [episode])
    artifact, _ = quantize_to_directory(policy.spinal, config, cal, cal, "episode 0",
                                        work / "artifact", {})
    rows = []
    for name in args.backends.split(","):
        steps = max(2, round(args.steps * STEP_SHARE.get(name, 1.0)))
        start = time.perf_counter()
        accel = make_accelerator(name, artifact, capacity=1, work_dir=work / name)
        startup = time.perf_counter() - start
        runtime = PolicyRuntime(policy, accel, config.runtime,
                                write_back=DatasetWriteBack(dataset))
        runtime.reset(episode.data.task)
        split = dict.fromkeys(("cortex", "cerebellum", "accelerator"), 0.0)
        start = time.perf_counter()
        for s in range(steps):
            rec = runtime.step(episode.data.states[s], episode.images.get(s))
            for key in split:
                split[key] += rec.timing[key]
        wall = time.perf_counter() - start
        runtime.close()
        accel.close()
        split["python_glue"] = wall - sum(split.values())
        rows.append({"backend": name, "steps": steps, "wall_s": wall,
                     "steps_per_s": steps / wall, "startup_s": startup,
                     "share": {k: v / wall for k, v in split.items()},
                     "seconds": split})
    emit({"benchmark": "host_loop", "config": DEFAULT_CONFIG.name, "dataset": args.dataset,
          "policy": DEFAULT_POLICY.name, "episode": 0,
          "cortex_every": config.runtime.cortex_every, "passes": config.policy.passes,
          "backends": rows}, args.json)


if __name__ == "__main__":
    main()
