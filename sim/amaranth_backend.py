"""Run the generated accelerator in Amaranth's simulator (the ``amaranth`` backend).

This is the unit-test simulator: pure Python, no build step, slow (Python runs every
cycle). The cocotb benches on Icarus and Verilator run the same design as Verilog with the
vectors preloaded into the simulation.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from amaranth.sim import Simulator

from spinal_hw import memimage
from spinal_hw.core import SpinalAccelerator
from spinal_hw.errors import SimulatorError
from spinal_hw.params import HardwareParams

from .results import COUNTERS, RTLRun

__all__ = ["external_memory", "run_amaranth"]


def external_memory(dut: SpinalAccelerator):
    """A testbench serving ``dut``'s external weight port like the Verilog harness's model
    (``sim/harness.py``): every request accepted, its first beat ``external_latency``
    cycles later, ``beats_per_row`` beats back to back, requests served in order."""
    hw = dut.hw
    beats = memimage.weight_beats(hw)
    B, L = hw.beats_per_row, hw.array.external_latency

    async def serve(ctx):
        ctx.set(dut.wreq.ready, 1)
        queue: deque[tuple[int, int]] = deque()
        cyc, base, k, active = 0, 0, 0, False
        # Each tick samples the cycle that ended and sets the outputs of the next one.
        async for _, _, valid, addr in ctx.tick().sample(dut.wreq.valid, dut.wreq.payload):
            if valid:
                queue.append((addr, cyc + L))
            if active:
                ctx.set(dut.wrsp.valid, 1)
                ctx.set(dut.wrsp.payload, beats[base + k])
                active, k = (False, k) if k == B - 1 else (True, k + 1)
            elif queue and queue[0][1] <= cyc + 1:
                addr0, _ = queue.popleft()
                base = addr0 * B
                ctx.set(dut.wrsp.valid, 1)
                ctx.set(dut.wrsp.payload, beats[base])
                active, k = B > 1, 1
            else:
                ctx.set(dut.wrsp.valid, 0)
            cyc += 1

    return serve


def run_amaranth(hw: HardwareParams, xq: np.ndarray, *, idle: float = 0.0,
                 backpressure: float = 0.0, seed: int = 0, max_cycles: int | None = None,
                 waves: str | None = None) -> RTLRun:
    """Stream ``xq [N, T, d_in]`` through the accelerator, one inference after another.

    ``idle`` and ``backpressure`` are the probabilities that the host holds ``valid`` low on
    the token stream or ``ready`` low on the action stream in a given cycle.
    """
    dut = SpinalAccelerator(hw)
    n, steps, d_in = xq.shape
    d_out = hw.layers[-1].n_out
    rng = np.random.default_rng(seed)
    actions = np.zeros((n, steps, d_out), dtype=np.int64)
    counters = {name: np.zeros(n, dtype=np.int64) for name in COUNTERS}
    counters["spike_counts"] = np.zeros((n, len(hw.spike_layers), steps), dtype=np.int64)
    counters["sat_current"] = np.zeros((n, len(hw.layers)), dtype=np.int64)
    counters["sat_membrane"] = np.zeros((n, len(hw.layers)), dtype=np.int64)
    limit = max_cycles or 10 * (n + 1) * (steps * (d_in + d_out) + 200 * hw.weight_rows + 1000)

    budget = [limit]

    async def tick(ctx, *signals):
        budget[0] -= 1
        if budget[0] < 0:
            raise SimulatorError(f"amaranth simulation exceeded {limit} cycles: the accelerator "
                                 f"stopped answering (done never rose)")
        # A tick resolves to (clock edge, reset active, *sampled values).
        _, _, *values = await ctx.tick().sample(*signals)
        return values

    async def bench(ctx):
        for k in range(n):
            for word in xq[k].reshape(-1):
                while rng.random() < idle:
                    await tick(ctx)
                ctx.set(dut.tokens.valid, 1)
                ctx.set(dut.tokens.payload, int(word))
                while not (await tick(ctx, dut.tokens.ready))[0]:
                    pass
                ctx.set(dut.tokens.valid, 0)
            got = []
            while len(got) < steps * d_out:
                ready = rng.random() >= backpressure
                ctx.set(dut.actions.ready, ready)
                payload, valid = await tick(ctx, dut.actions.payload, dut.actions.valid)
                if valid and ready:
                    got.append(payload)
            ctx.set(dut.actions.ready, 0)
            actions[k] = np.array(got).reshape(steps, d_out)
            for name in COUNTERS:
                counters[name][k] = ctx.get(getattr(dut, name))
            for i in range(len(hw.spike_layers)):
                for t in range(steps):
                    counters["spike_counts"][k, i, t] = ctx.get(dut.spike_counts[i * steps + t])
            for i in range(len(hw.layers)):
                counters["sat_current"][k, i] = ctx.get(dut.sat_current[i])
                counters["sat_membrane"][k, i] = ctx.get(dut.sat_membrane[i])

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    if hw.external_weights:
        sim.add_testbench(external_memory(dut), background=True)
    if waves:
        with sim.write_vcd(str(waves)):
            sim.run()
    else:
        sim.run()
    return RTLRun(actions, counters)
