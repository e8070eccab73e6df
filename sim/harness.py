"""The Verilog test harness around ``spinal_accel``: vectors in, results out, no Python per cycle.

``spinal_tb`` reads every input vector from ``vectors.hex`` and its knobs from
``knobs.hex`` (both in the simulator's working directory) at time 0 and again on each
rising edge of ``reload`` (a persistent session loads the next batch so), streams the vectors
into the accelerator with pseudo-random idle cycles, takes the actions with pseudo-random
back-pressure, records the event counters after each inference, and when the last
inference is done writes ``results.hex`` and ``counters.hex`` and raises ``finished``. On
Icarus a cocotb test only drives reset and waits for ``finished``: the harness makes its own
clock (``always #25``), so not even the clock crosses into Python. On Verilator the harness
takes ``clk`` as a port and a C++ main (sim/verilator_main.cpp, :mod:`sim.compiled`) drives
it, reset and reload: no cocotb, no VPI, no ``--timing``.

The harness is rendered from the generator's JSON (ports and widths), never from a second
copy of the parameters.
"""

from __future__ import annotations

from typing import Any

from quantize.backends import COUNTERS

__all__ = ["COUNTER_PORTS", "KNOBS", "counter_layout", "render_harness"]

#: Counter ports of ``spinal_accel`` recorded per inference, in bundle order (LSB first):
#: the one counter table's order, which is the core's signature's.
COUNTER_PORTS = COUNTERS

#: ``knobs.hex`` words: vector count, idle and back-pressure thresholds (of 256), LFSR seed.
KNOBS = ("vectors", "idle", "backpressure", "seed")


def counter_layout(info: dict[str, Any]) -> list[tuple[str, int]]:
    """``(port, width)`` of each recorded counter, LSB first in the bundle."""
    widths = {p["name"]: p["width"] for p in info["ports"]}
    return [(name, widths[name]) for name in COUNTER_PORTS]


def _external_memory(par: dict[str, Any], image: str) -> tuple[str, str]:
    """The external weight memory model (declarations, ports of the DUT): every request
    accepted, its first beat ``external_latency`` cycles later, ``beats_per_row`` beats
    back to back, in request order (as ``sim.amaranth_backend.external_memory``)."""
    bus, beats, lat = par["external_bus_bits"], par["beats_per_row"], par["external_latency"]
    rows = par["weight_rows"]
    aw = max(1, (rows - 1).bit_length())
    qd = 1 << max(1, (lat // beats + 4).bit_length())
    qb = qd.bit_length() - 1
    body = f"""\
  // External weight memory: {rows} rows of {beats} beat(s) of {bus} bits, latency {lat}.
  reg [{bus - 1}:0] wext [0:{rows * beats - 1}];
  initial $readmemh("{image}", wext);
  reg [31:0] cyc;
  reg [{aw - 1}:0] q_addr [0:{qd - 1}];
  reg [31:0] q_due [0:{qd - 1}];
  reg [{qb}:0] q_wp, q_rp;
  reg s_active;
  reg [31:0] s_base, s_k;
  reg wrsp_valid;
  reg [{bus - 1}:0] wrsp_payload;
  wire wreq_valid, wrsp_ready;
  wire [{aw - 1}:0] wreq_payload;
  always @(posedge clk) begin
    if (rst) begin
      cyc <= 0; q_wp <= 0; q_rp <= 0; s_active <= 0; wrsp_valid <= 0;
    end else begin
      cyc <= cyc + 1;
      if (wreq_valid) begin
        q_addr[q_wp[{qb - 1}:0]] <= wreq_payload;
        q_due[q_wp[{qb - 1}:0]] <= cyc + {lat};
        q_wp <= q_wp + 1;
      end
      if (s_active) begin
        wrsp_valid <= 1;
        wrsp_payload <= wext[s_base + s_k];
        if (s_k == {beats - 1}) s_active <= 0;
        s_k <= s_k + 1;
      end else if (q_rp != q_wp && q_due[q_rp[{qb - 1}:0]] <= cyc + 1) begin
        wrsp_valid <= 1;
        wrsp_payload <= wext[q_addr[q_rp[{qb - 1}:0]] * {beats}];
        s_base <= q_addr[q_rp[{qb - 1}:0]] * {beats};
        s_k <= 1;
        s_active <= {int(beats > 1)};
        q_rp <= q_rp + 1;
      end else begin
        wrsp_valid <= 0;
      end
    end
  end
"""
    ports = """,
    .wreq__valid(wreq_valid),
    .wreq__payload(wreq_payload),
    .wreq__ready(1'b1),
    .wrsp__valid(wrsp_valid),
    .wrsp__payload(wrsp_payload),
    .wrsp__ready(wrsp_ready)"""
    return body, ports


def render_harness(info: dict[str, Any], capacity: int, external_image: str | None = None,
                   *, self_clocked: bool = True) -> str:
    """Verilog text of ``spinal_tb`` for a design described by ``info``, holding up to
    ``capacity`` vectors; ``external_image`` is the absolute path of ``weights_ext.hex`` for
    a design that reads its weights through the external port.

    ``self_clocked=False`` makes ``clk`` an input port instead of a delay loop, for the
    compiled Verilator harness (sim/verilator_main.cpp), which drives it from C++ and so
    needs no ``--timing``; Icarus under cocotb keeps the self-clocked harness."""
    par = info["parameters"]
    ext_body, ext_ports = ("", "")
    if par.get("external_weights"):
        if external_image is None:
            raise ValueError("a design with external weights needs its weights_ext.hex")
        ext_body, ext_ports = _external_memory(par, external_image)
    ib, mb = par["input_bits"], par["membrane_bits"]
    tok, act = par["token_words"], par["action_words"]
    layout = counter_layout(info)
    cw = sum(w for _, w in layout)
    wires = "\n".join(f"  wire [{w - 1}:0] c_{name};" for name, w in layout)
    conns = ",\n".join(f"    .{name}(c_{name})" for name, _ in layout)
    bundle = ", ".join(f"c_{name}" for name, _ in reversed(layout))
    if self_clocked:
        clock_port = ""
        clock_body = ("  // The harness clocks itself, so no Python runs per cycle "
                      "(20 MHz: 50 ns period).\n  reg clk = 1'b0;\n  always #25 clk = ~clk;\n")
    else:
        clock_port, clock_body = "  input clk,\n", ""
    return f"""\
// Generated by sim/harness.py from {info["top"]}.json: do not edit.
`timescale 1ns/1ps
module spinal_tb (
{clock_port}  input rst,
  input reload,
  output reg finished
);
{clock_body}  localparam CAP = {capacity};
  localparam TOK = {tok};
  localparam ACT = {act};
  reg [{ib - 1}:0] vec [0:CAP*TOK-1];
  reg [{mb - 1}:0] res [0:CAP*ACT-1];
  reg [{cw - 1}:0] cnt [0:CAP-1];
  reg [31:0] knobs [0:{len(KNOBS) - 1}];
  initial begin
    $readmemh("knobs.hex", knobs);
    $readmemh("vectors.hex", vec);
  end
  // A session (sim/session.py) writes the next batch's files and pulses reload under reset.
  always @(posedge reload) begin
    $readmemh("knobs.hex", knobs);
    $readmemh("vectors.hex", vec);
  end
  wire [31:0] nvec = knobs[0];
  wire [31:0] idle = knobs[1];
  wire [31:0] bp = knobs[2];
  reg [31:0] lfsr;
  reg [31:0] vi, ri, ci;
  wire tokens_ready, actions_valid, busy, done;
  wire [{mb - 1}:0] actions_payload;
{wires}
{ext_body}  wire hold_src = lfsr[7:0] < idle[7:0];
  wire hold_snk = lfsr[15:8] < bp[7:0];
  wire tokens_valid = ~rst & ~finished & (vi < nvec * TOK) & ~hold_src;
  wire actions_ready = ~rst & ~hold_snk;
  {info["top"]} dut (
    .clk(clk),
    .rst(rst),
    .tokens__payload(vec[vi]),
    .tokens__valid(tokens_valid),
    .tokens__ready(tokens_ready),
    .actions__payload(actions_payload),
    .actions__valid(actions_valid),
    .actions__ready(actions_ready),
    .busy(busy),
    .done(done),
{conns}{ext_ports}
  );
  always @(posedge clk) begin
    if (rst) begin
      vi <= 0; ri <= 0; ci <= 0; finished <= 0;
      lfsr <= knobs[3] | 32'h1;
    end else begin
      // Galois LFSR, taps 32,22,2,1: one pseudo-random word per cycle for both knobs.
      lfsr <= {{1'b0, lfsr[31:1]}} ^ (lfsr[0] ? 32'h80200003 : 32'h0);
      if (tokens_valid & tokens_ready) vi <= vi + 1;
      if (actions_valid & actions_ready) begin
        res[ri] <= actions_payload;
        ri <= ri + 1;
      end
      if (done) begin
        cnt[ci] <= {{{bundle}}};
        ci <= ci + 1;
      end
      if (!finished && ci == nvec && nvec != 0) begin
        $writememh("results.hex", res, 0, nvec * ACT - 1);
        $writememh("counters.hex", cnt, 0, nvec - 1);
        finished <= 1;
      end
    end
  end
endmodule
"""
