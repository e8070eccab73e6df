// The start-up and shutdown shared by the compiled Verilator benches (sim/verilator_main.cpp,
// sim/axi_main.cpp): the model in its own context, the optional waveform, and a main that
// connects to the host's socket and serves it (sim/socket_loop.h).
//
// Each bench derives its Bench from BenchModel<Vtop> and keeps its own clock edge: the benches
// sample different handshakes between the edges, so only the waveform dump is shared.
//
//   bench_main<Bench>(argc, argv, start, respond)
//
// checks the arguments (SOCKET [TRACE]), builds the model, opens TRACE in a build made with
// --trace or --trace-fst (a build without tracing ignores it: the host asks for a waveform
// only from a traced build), calls start(bench) for the time-0 inputs and reset, connects,
// serves every request line through respond(bench, line), then closes the waveform and
// finalises the model. It returns the process's exit status: 2 on a usage error, 1 when the
// socket cannot be reached.

#ifndef SPINAL_SIM_BENCH_MODEL_H
#define SPINAL_SIM_BENCH_MODEL_H

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>

#include "socket_loop.h"
#include "verilated.h"
#if VM_TRACE_FST
#include "verilated_fst_c.h"
#elif VM_TRACE
#include "verilated_vcd_c.h"
#endif

template <typename Top>
struct BenchModel {
    VerilatedContext ctx;
    std::unique_ptr<Top> top;

    BenchModel() : top(std::make_unique<Top>(&ctx)) {}
    BenchModel(const BenchModel&) = delete;
    BenchModel& operator=(const BenchModel&) = delete;

    // Record every signal into the waveform at `path` from now on.
    void open_trace(const char* path) {
#if VM_TRACE
        ctx.traceEverOn(true);
        trace_ = std::make_unique<Trace>();
        top->trace(trace_.get(), 99);
        trace_->open(path);
#else
        (void)path;
#endif
    }

    // Write the settled signals at the current time into the waveform, if one is open.
    void dump() {
#if VM_TRACE
        if (trace_) trace_->dump(ctx.time());
#endif
    }

    void finish() {
#if VM_TRACE
        if (trace_) trace_->close();
#endif
        top->final();
    }

private:
#if VM_TRACE_FST
    using Trace = VerilatedFstC;
#elif VM_TRACE
    using Trace = VerilatedVcdC;
#endif
#if VM_TRACE
    std::unique_ptr<Trace> trace_;
#endif
};

template <typename Bench, typename Start, typename Respond>
int bench_main(int argc, char** argv, Start&& start, Respond&& respond) {
    if (argc < 2) {
        std::fprintf(stderr, "error: usage: %s SOCKET [TRACE]\n", argv[0]);
        return 2;
    }
    Bench bench;
    if (argc > 2) bench.open_trace(argv[2]);
    // Time 0 before the connection: the host writes a request's input files only once
    // connected, so the harness's time-0 $readmemh never reads them while they are replaced.
    start(bench);
    SocketLoop loop;
    if (!loop.connect(argv[1])) return 1;
    loop.serve([&](const std::string& line) { return respond(bench, line); });
    bench.finish();
    return 0;
}

#endif  // SPINAL_SIM_BENCH_MODEL_H
