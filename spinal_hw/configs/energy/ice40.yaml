# Energy coefficients of the spinal accelerator on a Lattice iCE40 UltraPlus (40 nm, 1.2 V).
# Read by spinal_hw/energy.py; docs/estimates.md explains the model. Derived from
# xilinx7.yaml by the C V^2 process factor, except the static power.
#
# Energy per inference = static_mw x latency + sum over events of count x energy per event.
# Event energies are first-order figures derived from published per-operation energies,
# not measurements on this design; each says how it was derived.
#
#  [H14] M. Horowitz, "Computing's energy problem", ISSCC 2014: 45 nm, 0.9 V: 8-bit multiply
#        0.2 pJ, 32-bit add 0.1 pJ, 32-bit multiply 3.1 pJ, 64-bit read of an 8 KB SRAM
#        10 pJ (REFERENCE section 3 quotes the arithmetic figures).
#  [KR07] I. Kuon, J. Rose, "Measuring the gap between FPGAs and ASICs", IEEE TCAD 26(2),
#        2007: FPGA dynamic power 7.1x (with hard multipliers and memories) to 14x (logic
#        only) that of a standard-cell ASIC; we use 10x.
#  Process scaling 45 nm/0.9 V -> 28 nm/1.0 V: C V^2 ~ (28/45) x (1.0/0.9)^2 = 0.77.
#
family: ice40
process: 40 nm low power, VCC 1.2 V
static_mw:
  value: 0.12
  source: "iCE40 UltraPlus Family Data Sheet (FPGA-DS-02008): typical core standby current
    of the UP5K, about 100 uA at 1.2 V"
events:
  accumulate_pj:
    value: 4.73
    source: "x2.06 from xilinx7.yaml (C V^2: 40 nm low power, VCC 1.2 V vs 28 nm / 1.0 V) of: [H14] 8-bit multiply + 32-bit add = 0.3 pJ, x10 [KR07], x0.77 process"
  serial_add_pj:
    value: 1.58
    source: "x2.06 from xilinx7.yaml (C V^2: 40 nm low power, VCC 1.2 V vs 28 nm / 1.0 V) of: one bit-plane cycle of a bit-serial PE (array.pe: bit_serial), which only adds: the
      32-bit add of accumulate_pj without its multiply, [H14] 0.1 pJ, x10 [KR07], x0.77
      process. Charged on every plane cycle the accumulates counter counts, an upper bound:
      a clear bit holds the accumulator. Left out: the feed's shift and negate of the
      weight by the plane ([H14] gives no shifter or mux figure; it switches once per
      column, or row and column in row_parallel, and plane cycle, not per add)"
  weight_read_pj_per_bit:
    value: 0.494
    source: "x2.06 from xilinx7.yaml (C V^2: 40 nm low power, VCC 1.2 V vs 28 nm / 1.0 V) of: [H14] 10 pJ / 64 bits = 0.156 pJ/bit, x2 for block-RAM routing (assumed),
      x0.77 process"
  external_read_pj_per_bit:
    value: 20
    source: "weight bits read through the external port (array.weight_budget_kbit) from
      DRAM: [H14] 1.3-2.6 nJ per 64-bit DRAM access = 20-40 pJ/bit; the lower end, the
      DRAM alone (the FPGA's memory controller and PHY are not counted)"
  neuron_update_pj:
    value: 204
    source: "x2.06 from xilinx7.yaml (C V^2: 40 nm low power, VCC 1.2 V vs 28 nm / 1.0 V) of: one neuron-unit step: 4 multiplies of <= 32 bits (N*A, S1*R, D*G, beta*mem)
      and 5 adds: [H14] 4 x 3.1 + 5 x 0.1 = 12.9 pJ, x10 [KR07], x0.77 process"
  writeback_pj:
    value: 12.3
    source: "x2.06 from xilinx7.yaml (C V^2: 40 nm low power, VCC 1.2 V vs 28 nm / 1.0 V) of: one neuron written back: a 16-bit buffer word at weight_read_pj_per_bit
      (3.8 pJ) and three 32-bit detector adds ([H14] 0.1 pJ x10 x0.77 each)"
  spike_pj:
    value: 3.09
    source: "x2.06 from xilinx7.yaml (C V^2: 40 nm low power, VCC 1.2 V vs 28 nm / 1.0 V) of: one spike: an active-list append and a counter increment, two 32-bit adds
      ([H14] 0.1 pJ x10 x0.77) and an 8-bit list write"
  io_word_pj:
    value: 6.17
    source: "x2.06 from xilinx7.yaml (C V^2: 40 nm low power, VCC 1.2 V vs 28 nm / 1.0 V) of: one host stream word: an 8-bit input-buffer write at weight_read_pj_per_bit
      and the stream handshake logic"
  clock_pj_per_pe_cycle:
    value: 1.03
    source: "x2.06 from xilinx7.yaml (C V^2: 40 nm low power, VCC 1.2 V vs 28 nm / 1.0 V) of: about 50 clocked flip-flops per PE (accumulator, membrane and spike registers)
      x 10 fF of clock load each at 1.0 V (10 fJ), assumed"
  control_pj_per_cycle:
    value: 61.7
    source: "x2.06 from xilinx7.yaml (C V^2: 40 nm low power, VCC 1.2 V vs 28 nm / 1.0 V) of: sequencer and counters (about 2,000 flip-flops x 10 fJ) plus the global
      clock buffer and spines (about 1 mW per 100 MHz, assumed)"
