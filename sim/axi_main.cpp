// The compiled Verilator bench of the AXI shell (<prefix>_axi, spinal_hw/shell/axi.py): a small
// C++ main that owns the clock and aresetn and three bus drivers, an AXI4-Stream source on
// s_axis, an AXI4-Stream sink on m_axis and an AXI4-Lite master on s_axil, and serves the
// transactions of the host driver's transport (sim/axi_backend.py, SocketTransport) over a
// Unix socket. Python sees one line per transaction, never a clock cycle.
//
//   axi_exe SOCKET [TRACE]
//
// Built by sim/axi_backend.py with --prefix Vshell (the top's class, whatever its module
// name) and -DTOKEN_BYTES=n -DACTION_BYTES=m (the streams' TDATA bytes, at most 8). Requests,
// one line each, one answer line each ("error ..." when one fails):
//   reset CYCLES              aresetn low for CYCLES cycles, queues and packets dropped: "ok"
//   knobs IDLE BP SEED        TVALID pauses on s_axis and TREADY pauses on m_axis, thresholds
//                             of 256 per cycle from a Galois LFSR seeded with SEED: "ok"
//   write OFFSET VALUE        one AXI4-Lite write, all byte strobes: "ok BRESP"
//   read OFFSET...            AXI4-Lite reads, in order: "ok RRESP:VALUE ..." (hex)
//   send HEX                  queue a token packet of TOKEN_BYTES-byte beats, TLAST on its
//                             last beat, returning at once (the source feeds it while the
//                             clock runs for any later request): "ok"
//   recv TIMEOUT              run the clock until the sink holds a whole action packet (up to
//                             its TLAST beat): "data HEX", or "error ..." past TIMEOUT cycles
//   irq TIMEOUT               run until irq is high: "irq 1", or "irq 0" past TIMEOUT cycles
//   cycles N                  run N cycles: "ok"
//   stats                     "stats CYCLES SECONDS": cycles simulated and the wall-clock time
//                             spent simulating them since the start (for bench/)
//   axiram BASE LATENCY FILE  (a build with -DAXI_DATA_BITS=n: the shell's AXI4 read master)
//                             load the memory the master reads: FILE's hex lines (one
//                             AXI_DATA_BITS beat each) from byte BASE (hex) on; it takes every
//                             address at once and answers each burst LATENCY cycles after its
//                             AR handshake, in order, beats back to back (the memory the cycle
//                             model assumes); outside the image it answers DECERR: "ok BEATS"
//   quit                      end the process (the trace is closed).
// Drivers change inputs after the falling edge; a transfer is the valid & ready seen just
// before the rising edge, as on a real bus. A source keeps TVALID (and the beat) once it
// raised it until the beat is taken, as AXI4-Stream requires; only a new beat is paused.

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "Vshell.h"
#include "bench_model.h"

#ifndef TOKEN_BYTES
#error "build with -DTOKEN_BYTES=<bytes of s_axis_tdata>"
#endif
#ifndef ACTION_BYTES
#error "build with -DACTION_BYTES=<bytes of m_axis_tdata>"
#endif

#ifdef AXI_DATA_BITS
#include <fstream>
#endif

namespace {

// Half a period of a 100 MHz aclk in the 1 ps precision of the build (the time axis of a
// waveform only; nothing here depends on it).
constexpr uint64_t kHalfPeriod = 5000;

struct Beat {
    uint64_t data;
    bool last;
};

#ifdef AXI_DATA_BITS
// RDATA of any width: Verilator's port is a scalar up to 64 bits, a VlWide beyond.
constexpr int kLaneWords = AXI_DATA_BITS / 32;
inline void put(QData& port, const uint32_t* w) {
    port = static_cast<QData>(w[0]) | (static_cast<QData>(w[1]) << 32);
}
template <std::size_t N>
inline void put(VlWide<N>& port, const uint32_t* w) {
    for (std::size_t k = 0; k < N; ++k) port[k] = w[k];
}

struct Burst {
    uint64_t due, addr;
    uint32_t beats;
};
#endif

struct Bench : BenchModel<Vshell> {
    uint64_t ticks = 0;
    double sim_seconds = 0.0;
    // Stall knobs (of 256) and the LFSR they draw from.
    uint32_t idle = 0, bp = 0, lfsr = 1;
    // s_axis source: queued beats; whether the head beat is being offered.
    std::deque<Beat> tokens;
    bool offering = false;
    // m_axis sink: the beats of the packet being received, whole packets.
    std::vector<uint8_t> partial;
    std::deque<std::vector<uint8_t>> packets;
#ifdef AXI_DATA_BITS
    // The AXI4 memory: the image (kLaneWords words a beat), its base, the bursts accepted.
    std::vector<uint32_t> ram;
    uint64_t ram_base = 0;
    uint32_t latency = 1;
    std::deque<Burst> bursts;
    bool serving = false;
    Burst cur{};
    uint32_t beat = 0;
    const uint32_t zeros[kLaneWords] = {0};

    void drive_memory() {
        top->m_axi_arready = 1;
        if (!serving && !bursts.empty() && bursts.front().due <= ticks) {
            cur = bursts.front();
            bursts.pop_front();
            serving = true;
            beat = 0;
        }
        top->m_axi_rvalid = serving;
        top->m_axi_rid = 0;
        if (serving) {
            const uint64_t lane = AXI_DATA_BITS / 8;
            const uint64_t addr = cur.addr + beat * lane;
            const uint64_t index = (addr - ram_base) / lane;
            const bool inside = addr >= ram_base && index < ram.size() / kLaneWords;
            put(top->m_axi_rdata, inside ? &ram[index * kLaneWords] : zeros);
            top->m_axi_rresp = inside ? 0 : 3;
            top->m_axi_rlast = beat + 1 == cur.beats;
        } else {
            top->m_axi_rlast = 0;
        }
    }

    bool load_memory(const char* path, uint64_t base, uint32_t lat) {
        std::ifstream in(path);
        if (!in) return false;
        ram.clear();
        std::string line;
        while (std::getline(in, line)) {
            if (line.empty() || line[0] == '/') continue;
            // Hex digits, most significant first: word k holds digits from the end.
            std::vector<uint32_t> words(kLaneWords, 0);
            const int n = static_cast<int>(line.size());
            for (int d = 0; d < n && d < AXI_DATA_BITS / 4; ++d) {
                const int v = hex_value(line[n - 1 - d]);
                if (v < 0) return false;
                words[d / 8] |= static_cast<uint32_t>(v) << (4 * (d % 8));
            }
            ram.insert(ram.end(), words.begin(), words.end());
        }
        ram_base = base;
        latency = lat;
        bursts.clear();
        serving = false;
        return true;
    }

    static int hex_value(char c) {
        if (c >= '0' && c <= '9') return c - '0';
        if (c >= 'a' && c <= 'f') return c - 'a' + 10;
        if (c >= 'A' && c <= 'F') return c - 'A' + 10;
        return -1;
    }
#endif

    // One clock cycle: drive the inputs, settle, sample the handshakes, rising edge.
    void tick() {
        ++ticks;
        lfsr = (lfsr >> 1) ^ ((lfsr & 1u) ? 0x80200003u : 0u);
        if (!offering && !tokens.empty() && (lfsr & 0xFFu) >= idle) offering = true;
        top->s_axis_tvalid = offering;
        if (offering) {
            top->s_axis_tdata = tokens.front().data;
            top->s_axis_tlast = tokens.front().last;
        } else {
            top->s_axis_tlast = 0;
        }
        top->m_axis_tready = ((lfsr >> 8) & 0xFFu) >= bp;
#ifdef AXI_DATA_BITS
        drive_memory();
#endif
        top->aclk = 0;
        top->eval();
#ifdef AXI_DATA_BITS
        const bool ar_fire = top->m_axi_arvalid && top->m_axi_arready;
        const uint64_t ar_addr = top->m_axi_araddr;
        const uint32_t ar_beats = static_cast<uint32_t>(top->m_axi_arlen) + 1;
        const bool r_fire = top->m_axi_rvalid && top->m_axi_rready;
#endif
        const bool s_fire = top->s_axis_tvalid && top->s_axis_tready;
        const bool m_fire = top->m_axis_tvalid && top->m_axis_tready;
        const uint64_t m_data = top->m_axis_tdata;
        const bool m_last = top->m_axis_tlast;
        dump();
        ctx.timeInc(kHalfPeriod);
        top->aclk = 1;
        top->eval();
        dump();
        ctx.timeInc(kHalfPeriod);
        if (s_fire) {
            tokens.pop_front();
            offering = false;
        }
#ifdef AXI_DATA_BITS
        if (ar_fire) bursts.push_back({ticks + latency, ar_addr, ar_beats});
        if (r_fire && ++beat == cur.beats) serving = false;
#endif
        if (m_fire) {
            for (int k = 0; k < ACTION_BYTES; ++k) partial.push_back((m_data >> (8 * k)) & 0xFF);
            if (m_last) {
                packets.push_back(std::move(partial));
                partial.clear();
            }
        }
    }

    void cycles(uint64_t n) {
        for (uint64_t k = 0; k < n; ++k) tick();
    }

    void reset(uint64_t n) {
        top->aresetn = 0;
        top->s_axil_awvalid = top->s_axil_wvalid = top->s_axil_bready = 0;
        top->s_axil_arvalid = top->s_axil_rready = 0;
        tokens.clear();
        offering = false;
#ifdef AXI_DATA_BITS
        bursts.clear();
        serving = false;
#endif
        cycles(n);
        partial.clear();
        packets.clear();
        top->aresetn = 1;
        cycles(2);
    }

    // One AXI4-Lite write (address and data offered together); BRESP, or -1 past `timeout`.
    int write(uint32_t addr, uint32_t value, uint64_t timeout) {
        top->s_axil_awaddr = addr;
        top->s_axil_awprot = 0;
        top->s_axil_wdata = value;
        top->s_axil_wstrb = 0xF;
        top->s_axil_awvalid = top->s_axil_wvalid = 1;
        top->s_axil_bready = 1;
        bool aw = false, w = false;
        int resp = -1;
        for (uint64_t k = 0; k < timeout && resp < 0; ++k) {
            top->aclk = 0;
            top->eval();
            const bool aw_fire = top->s_axil_awvalid && top->s_axil_awready;
            const bool w_fire = top->s_axil_wvalid && top->s_axil_wready;
            const bool b_fire = top->s_axil_bvalid && top->s_axil_bready;
            const int bresp = top->s_axil_bresp;
            tick();
            if (aw_fire) { aw = true; top->s_axil_awvalid = 0; }
            if (w_fire) { w = true; top->s_axil_wvalid = 0; }
            if (b_fire && aw && w) resp = bresp;
        }
        top->s_axil_awvalid = top->s_axil_wvalid = top->s_axil_bready = 0;
        return resp;
    }

    // One AXI4-Lite read: (RRESP << 32) | RDATA, or -1 past `timeout`.
    int64_t read(uint32_t addr, uint64_t timeout) {
        top->s_axil_araddr = addr;
        top->s_axil_arprot = 0;
        top->s_axil_arvalid = 1;
        top->s_axil_rready = 1;
        bool ar = false;
        int64_t got = -1;
        for (uint64_t k = 0; k < timeout && got < 0; ++k) {
            top->aclk = 0;
            top->eval();
            const bool ar_fire = top->s_axil_arvalid && top->s_axil_arready;
            const bool r_fire = top->s_axil_rvalid && top->s_axil_rready;
            const int64_t word = (static_cast<int64_t>(top->s_axil_rresp) << 32)
                                 | static_cast<uint32_t>(top->s_axil_rdata);
            tick();
            if (ar_fire) { ar = true; top->s_axil_arvalid = 0; }
            if (r_fire && ar) got = word;
        }
        top->s_axil_arvalid = top->s_axil_rready = 0;
        return got;
    }
};

int hex_digit(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

constexpr uint64_t kLiteTimeout = 1000;

// Serve one request line (the protocol above): its answer line.
std::string respond(Bench& bench, const std::string& line) {
    const auto start = std::chrono::steady_clock::now();
    const uint64_t ticks0 = bench.ticks;
    char verb[16] = {0};
    std::sscanf(line.c_str(), "%15s", verb);
    const char* rest = line.c_str() + std::strlen(verb);
    std::string answer;
    if (std::strcmp(verb, "reset") == 0) {
        unsigned long long n = 4;
        std::sscanf(rest, "%llu", &n);
        bench.reset(n);
        answer = "ok";
    } else if (std::strcmp(verb, "knobs") == 0) {
        unsigned idle = 0, bp = 0, seed = 1;
        std::sscanf(rest, "%u %u %u", &idle, &bp, &seed);
        bench.idle = idle;
        bench.bp = bp;
        bench.lfsr = seed | 1u;
        answer = "ok";
    } else if (std::strcmp(verb, "write") == 0) {
        unsigned long offset = 0, value = 0;
        if (std::sscanf(rest, "%lx %lx", &offset, &value) != 2) {
            answer = "error write needs OFFSET VALUE";
        } else {
            const int resp = bench.write(offset, value, kLiteTimeout);
            char tmp[64];
            if (resp < 0)
                std::snprintf(tmp, sizeof(tmp), "error write 0x%lx got no BRESP", offset);
            else
                std::snprintf(tmp, sizeof(tmp), "ok %d", resp);
            answer = tmp;
        }
    } else if (std::strcmp(verb, "read") == 0) {
        answer = "ok";
        const char* p = rest;
        char* end = nullptr;
        while (true) {
            const unsigned long offset = std::strtoul(p, &end, 16);
            if (end == p) break;
            p = end;
            const int64_t word = bench.read(offset, kLiteTimeout);
            char tmp[64];
            if (word < 0) {
                std::snprintf(tmp, sizeof(tmp), "error read 0x%lx got no RVALID", offset);
                answer = tmp;
                break;
            }
            std::snprintf(tmp, sizeof(tmp), " %x:%x", static_cast<unsigned>(word >> 32),
                          static_cast<unsigned>(word & 0xFFFFFFFFu));
            answer += tmp;
        }
    } else if (std::strcmp(verb, "send") == 0) {
        const char* p = rest;
        while (*p == ' ') ++p;
        const size_t digits = std::strlen(p);
        const size_t beat_digits = 2 * TOKEN_BYTES;
        if (digits == 0 || digits % beat_digits) {
            answer = "error send needs whole beats of " + std::to_string(TOKEN_BYTES) +
                     " bytes in hex";
        } else {
            const size_t beats = digits / beat_digits;
            bool bad = false;
            for (size_t b = 0; b < beats && !bad; ++b) {
                uint64_t data = 0;
                for (int k = 0; k < TOKEN_BYTES; ++k) {
                    const int hi = hex_digit(p[b * beat_digits + 2 * k]);
                    const int lo = hex_digit(p[b * beat_digits + 2 * k + 1]);
                    if (hi < 0 || lo < 0) { bad = true; break; }
                    data |= static_cast<uint64_t>(hi * 16 + lo) << (8 * k);
                }
                bench.tokens.push_back({data, b == beats - 1});
            }
            answer = bad ? "error send: not hex" : "ok";
        }
    } else if (std::strcmp(verb, "recv") == 0) {
        unsigned long long timeout = 1000000;
        std::sscanf(rest, "%llu", &timeout);
        for (unsigned long long k = 0; k < timeout && bench.packets.empty(); ++k) bench.tick();
        if (bench.packets.empty()) {
            answer = "error no action packet (TLAST) within " + std::to_string(timeout) +
                     " cycles";
        } else {
            static const char kHex[] = "0123456789abcdef";
            answer = "data ";
            for (uint8_t byte : bench.packets.front()) {
                answer += kHex[byte >> 4];
                answer += kHex[byte & 0xF];
            }
            bench.packets.pop_front();
        }
    } else if (std::strcmp(verb, "irq") == 0) {
        unsigned long long timeout = 1000000;
        std::sscanf(rest, "%llu", &timeout);
        for (unsigned long long k = 0; k < timeout && !bench.top->irq; ++k) bench.tick();
        answer = bench.top->irq ? "irq 1" : "irq 0";
    } else if (std::strcmp(verb, "cycles") == 0) {
        unsigned long long n = 0;
        std::sscanf(rest, "%llu", &n);
        bench.cycles(n);
        answer = "ok";
    } else if (std::strcmp(verb, "axiram") == 0) {
#ifdef AXI_DATA_BITS
        unsigned long long base = 0;
        unsigned lat = 1;
        char path[4096] = {0};
        if (std::sscanf(rest, "%llx %u %4095s", &base, &lat, path) != 3 || lat < 1) {
            answer = "error axiram needs BASE LATENCY FILE (latency at least 1)";
        } else if (!bench.load_memory(path, base, lat)) {
            answer = std::string("error axiram cannot read ") + path;
        } else {
            answer = "ok " + std::to_string(bench.ram.size() / kLaneWords);
        }
#else
        answer = "error axiram: this design has no AXI4 read master";
#endif
    } else if (std::strcmp(verb, "stats") == 0) {
        char tmp[96];
        std::snprintf(tmp, sizeof(tmp), "stats %llu %.6f",
                      static_cast<unsigned long long>(bench.ticks), bench.sim_seconds);
        answer = tmp;
    } else {
        answer = "error unknown request '" + line.substr(0, 40) + "'";
    }
    if (bench.ticks != ticks0) {
        const std::chrono::duration<double> took = std::chrono::steady_clock::now() - start;
        bench.sim_seconds += took.count();
    }
    return answer;
}

}  // namespace

int main(int argc, char** argv) {
    return bench_main<Bench>(
        argc, argv,
        [](Bench& bench) {
            bench.top->aclk = 0;
            bench.top->s_axis_tvalid = 0;
            bench.top->m_axis_tready = 0;
            bench.reset(4);
        },
        respond);
}
