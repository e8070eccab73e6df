// The C++ main of the lockstep bench (sim/equivalence.py): two designs with the same ports run
// side by side in `lockstep`, which draws their shared inputs from its own generator and
// compares every output on every cycle; this main only drives the clock and reads the result.
//
//   spinal_tb_exe CYCLES SEED
//
// It prints one JSON line: the cycles run, the inferences and action words the first design
// completed, the resets the stimulus gave, and the first cycle on which an output differed
// with the mask of the outputs that differed then (-1 and 0 when none did). It stops at the
// first difference.

#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <memory>

#include "Vlockstep.h"
#include "verilated.h"

int main(int argc, char** argv) {
    if (argc != 3) {
        std::fprintf(stderr, "usage: %s CYCLES SEED\n", argv[0]);
        return 2;
    }
    const uint64_t cycles = std::strtoull(argv[1], nullptr, 10);
    const uint64_t seed = std::strtoull(argv[2], nullptr, 10);
    auto ctx = std::make_unique<VerilatedContext>();
    auto top = std::make_unique<Vlockstep>(ctx.get());
    top->seed = seed;
    top->clk = 0;
    top->eval();
    uint64_t inferences = 0, actions = 0, resets = 0, cycle = 0;
    int64_t first = -1;
    uint64_t mask = 0;
    for (; cycle < cycles; ++cycle) {
        // The outputs settle on the inputs drawn for this cycle before the edge samples them.
        if (top->mismatch) {
            first = static_cast<int64_t>(cycle);
            mask = top->mismatch;
            break;
        }
        inferences += top->done_pulse;
        actions += top->action_fire;
        resets += top->reset_drawn;
        top->clk = 1;
        top->eval();
        top->clk = 0;
        top->eval();
    }
    std::printf("{\"cycles\": %" PRIu64 ", \"inferences\": %" PRIu64 ", \"actions\": %" PRIu64
                ", \"resets\": %" PRIu64 ", \"first_mismatch\": %" PRId64
                ", \"mismatch_mask\": %" PRIu64 "}\n",
                cycle, inferences, actions, resets, first, mask);
    top->final();
    return 0;
}
