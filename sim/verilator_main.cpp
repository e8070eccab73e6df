// The compiled Verilator harness of spinal_tb (sim/harness.py, clocked from its `clk` port):
// a small C++ main that drives the clock, reset and reload and answers the request protocol of
// sim/session.py over a Unix socket, so that no Python and no VPI run while the design does.
//
//   spinal_tb_exe SOCKET [TRACE]
//
// It connects to SOCKET and answers one line per request, the same protocol the cocotb
// module sim/cocotb_session.py serves on Icarus:
//   run N TIMEOUT [RESET_AT]  the host has written vectors.hex and knobs.hex in the working
//                             directory: hold reset and pulse reload for two cycles (the
//                             harness reads the files), release reset, optionally reset again
//                             for two cycles RESET_AT cycles later, run until `finished`
//                             (the harness has then written results.hex and counters.hex):
//                             answers "done CYCLES SECONDS" (the clock cycles it simulated
//                             and the wall-clock time that took, for bench/), or
//                             "error ..." past TIMEOUT cycles.
//   quit                      ends the process.
// TRACE, in a build made with --trace or --trace-fst, is the waveform file to write.

#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>

#include "Vspinal_tb.h"
#include "bench_model.h"

namespace {

// Half a period of the harness's 20 MHz clock, in the 1 ps time precision of the build.
constexpr uint64_t kHalfPeriod = 25000;

struct Bench : BenchModel<Vspinal_tb> {
    // Settle the inputs just set (a rising `reload` reads the files here), then one cycle.
    void settle() {
        top->eval();
    }

    uint64_t ticks = 0;

    void tick() {
        ++ticks;
        top->clk = 1;
        top->eval();
        dump();
        ctx.timeInc(kHalfPeriod);
        top->clk = 0;
        top->eval();
        dump();
        ctx.timeInc(kHalfPeriod);
    }

    void cycles(uint64_t n) {
        for (uint64_t k = 0; k < n; ++k) tick();
    }

    // Hold reset (and reload) for two cycles, as sim/cocotb_session.py does.
    void reset(bool reload) {
        top->rst = 1;
        top->reload = reload;
        settle();
        cycles(2);
        top->reload = 0;
        top->rst = 0;
        settle();
    }

    // Run until the harness raises `finished`; false past `timeout` cycles.
    bool until_finished(uint64_t timeout) {
        for (uint64_t k = 0; k < timeout; ++k) {
            tick();
            if (top->finished) return true;
        }
        return false;
    }
};

// Serve one request line (the protocol above): its answer line.
std::string respond(Bench& bench, const std::string& line) {
    char verb[16] = {0};
    unsigned long long n = 0, timeout = 0, reset_at = 0;
    const int got = std::sscanf(line.c_str(), "%15s %llu %llu %llu", verb, &n, &timeout,
                                &reset_at);
    if (got < 3 || std::strcmp(verb, "run") != 0) return "error unknown request '" + line + "'";
    const auto start = std::chrono::steady_clock::now();
    bench.ticks = 0;
    bench.reset(true);
    if (got == 4 && reset_at) {
        // A reset in the middle of an inference: the harness restarts every vector.
        bench.cycles(reset_at);
        bench.reset(false);
    }
    char out[160];
    if (bench.until_finished(timeout)) {
        const std::chrono::duration<double> took = std::chrono::steady_clock::now() - start;
        std::snprintf(out, sizeof(out), "done %llu %.6f",
                      static_cast<unsigned long long>(bench.ticks), took.count());
    } else {
        std::snprintf(out, sizeof(out), "error the accelerator did not finish %llu inferences "
                      "within %llu cycles (done never rose)", n, timeout);
    }
    return out;
}

}  // namespace

int main(int argc, char** argv) {
    return bench_main<Bench>(
        argc, argv,
        [](Bench& bench) {
            // Time 0: the harness's initial blocks read the placeholder inputs; then idle in
            // reset.
            bench.top->clk = 0;
            bench.reset(false);
        },
        respond);
}
