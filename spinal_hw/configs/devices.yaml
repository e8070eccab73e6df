# FPGA devices the estimates and the sizing search know, with their capacities from the
# vendors' family datasheets (logic LUTs, flip-flops, block RAMs in the unit the family's
# estimate reports, hard multipliers/DSP slices). `nextpnr` names the nextpnr-ecp5 device
# flag and package for the devices it can place and route.
#
# Sources: Xilinx DS180 "7 Series FPGAs Data Sheet: Overview" (table 2, Artix-7; table 4,
# Kintex-7; table 5, Virtex-7) and DS190 "Zynq-7000 SoC Data Sheet: Overview" (BRAM in 36 Kb blocks; DSP48E1
# slices); Lattice FPGA-DS-02012 "ECP5 and ECP5-5G Family Data Sheet" (table 1.1: LUTs, EBR
# sysMEM blocks of 18 Kb, 18x18 multipliers); Lattice "iCE40 UltraPlus Family Data Sheet"
# (FPGA-DS-02008: 4 Kb EBR, SB_MAC16 DSPs). The ice40 family is synthesised for the
# UltraPlus (synth_ice40 -dsp).
xc7a35t:    {family: xilinx7, lut: 20800, ff: 41600, bram: 50, dsp: 90}
xc7a100t:   {family: xilinx7, lut: 63400, ff: 126800, bram: 135, dsp: 240}
xc7a200t:   {family: xilinx7, lut: 133800, ff: 267600, bram: 365, dsp: 740}
xc7z020:    {family: xilinx7, lut: 53200, ff: 106400, bram: 140, dsp: 220}
xc7k325t:   {family: xilinx7, lut: 203800, ff: 407600, bram: 445, dsp: 840}
xc7vx690t:  {family: xilinx7, lut: 433200, ff: 866400, bram: 1470, dsp: 3600}
LFE5U-25F:  {family: ecp5, lut: 24288, ff: 24288, bram: 56, dsp: 28,
             nextpnr: {flag: --25k, package: CABGA256, speed: 6}}
LFE5U-45F:  {family: ecp5, lut: 43848, ff: 43848, bram: 108, dsp: 72,
             nextpnr: {flag: --45k, package: CABGA381, speed: 6}}
LFE5U-85F:  {family: ecp5, lut: 83640, ff: 83640, bram: 208, dsp: 156,
             nextpnr: {flag: --85k, package: CABGA381, speed: 6}}
iCE40UP5K:  {family: ice40, lut: 5280, ff: 5280, bram: 30, dsp: 8}
