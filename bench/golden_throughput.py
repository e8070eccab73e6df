"""Golden-model throughput: inferences per second on one core, vectorised over the batch.

Usage: ``.venv/bin/python bench/golden_throughput.py [--config CFG] [--batch 1000]
[--repeats 5] [--json OUT]``. Prints a JSON record; docs/results.md quotes it. Aim (numerical-core
issue): >= 2000 inferences/s on the compact config.
"""

from __future__ import annotations

import os

# One core: pin every thread pool before numpy and torch load.
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from _record import emit  # noqa: E402

from quantize.emulate import EmulatedSpinalSNN  # noqa: E402
from quantize.golden import GoldenModel  # noqa: E402
from quantize.latents import synthetic_latents  # noqa: E402
from quantize.quantizer import quantize_model  # noqa: E402
from quantize.spinal import build_model  # noqa: E402
from spinal_hw.config import load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def best_rate(fn, batch: int, repeats: int) -> float:
    fn()  # warm-up
    best = min(_timed(fn) for _ in range(repeats))
    return batch / best


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "spinal_hw" / "configs" / "compact.yaml"))
    parser.add_argument("--batch", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", default=None, help="also write the record here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = load_config(args.config)
    net = config.network
    model = build_model(net, 0)
    artifact = quantize_model(model, config, synthetic_latents(128, net.timesteps, net.d_in, 0))
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(args.batch, net.timesteps, net.d_in, 1))
    emu = EmulatedSpinalSNN(artifact)
    x_t = torch.from_numpy(xq)
    record = {
        "benchmark": "golden_throughput",
        "config": str(Path(args.config).relative_to(ROOT)) if Path(args.config).is_relative_to(
            ROOT) else args.config,
        "batch": args.batch, "timesteps": net.timesteps, "threads": 1,
        "golden_inferences_per_s": round(best_rate(lambda: golden(xq), args.batch,
                                                   args.repeats), 1),
        "emulation_inferences_per_s": round(best_rate(lambda: emu(x_t), args.batch,
                                                      args.repeats), 1),
        "machine": platform.processor() or platform.machine(),
        "numpy": np.__version__, "torch": torch.__version__,
    }
    emit(record, args.json)


if __name__ == "__main__":
    main()
