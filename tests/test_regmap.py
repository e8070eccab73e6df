"""The register-map table (spinal_hw/shell/regmap.py) and its renderings: layout, every core
counter mapped, the JSON round trip, the C header compiled and read back by a C program,
the Markdown table and docs/registers.md, and the shell's decode refusing a register it does
not implement."""

from __future__ import annotations

import json
import subprocess

import pytest
from amaranth.hdl import Fragment

from quantize.backends import COUNTER_TABLE
from quantize.flow import untrained_artifact
from spinal_hw.config import ArrayConfig, load_config
from spinal_hw.params import HardwareParams
from spinal_hw.shell.axi import AxiShell
from spinal_hw.shell.regmap import MAGIC, Register, RegisterMap, register_map

from .conftest import CONFIGS, ROOT

DIGEST = "0123456789abcdef" * 4


@pytest.fixture(scope="module")
def hw():
    return HardwareParams.from_artifact(untrained_artifact(load_config(CONFIGS / "compact.yaml")))


def test_layout_is_word_aligned_unique_and_fits_the_window(hw):
    regs = register_map(hw, DIGEST, "p0")
    offsets = [r.offset for r in regs.registers]
    assert offsets == sorted(offsets) and len(set(offsets)) == len(offsets)
    assert all(o % 4 == 0 for o in offsets) and offsets[-1] + 4 <= 1 << regs.addr_bits
    assert len({r.name for r in regs.registers}) == len(regs.registers)
    assert regs["MAGIC"].offset == 0 and regs["MAGIC"].value == MAGIC
    assert regs["VERSION"].offset == 4
    assert "".join(f"{regs[f'HASH_{k}'].value:08x}" for k in range(4)) == DIGEST[:32]


def test_every_core_counter_and_parameter_is_mapped(hw):
    regs = register_map(hw, DIGEST)
    arrays = regs.arrays()
    T, layers, spiking = hw.rows, len(hw.layers), len(hw.spike_layers)
    for c in COUNTER_TABLE:
        if not c.shape:
            assert regs[c.name.upper()].counter == c.name
        else:
            shape = [layers] if c.shape == "layers" else [spiking, T]
            assert arrays[c.name.upper()]["shape"] == shape, c.name
            assert arrays[c.name.upper()]["counter"] == c.name
    assert regs["TOKEN_WORDS"].value == T * hw.layers[0].n_in
    assert regs["ACTION_WORDS"].value == T * hw.layers[-1].n_out
    assert [regs[f"LAYER_OUT_{k}"].value for k in range(layers)] == [la.n_out
                                                                    for la in hw.layers]
    assert regs["CLOCK_KHZ"].value == round(hw.array.clock_mhz * 1000)
    assert regs["NEURON_SHARE"].value == hw.array.neuron_share == 1
    assert "WEIGHT_BASE_LO" not in regs


def test_external_weights_get_a_base_address_register(hw):
    ext = HardwareParams.from_artifact(hw.artifact, ArrayConfig(columns=16,
                                                                weight_budget_kbit=1))
    regs = register_map(ext, DIGEST)
    assert regs["WEIGHT_PLACEMENT"].value == 1
    assert regs["WEIGHT_BASE_LO"].access == regs["WEIGHT_BASE_HI"].access == "rw"


def test_json_round_trip_and_refusals(hw):
    regs = register_map(hw, DIGEST, "p0")
    data = json.loads(json.dumps(regs.to_json()))
    assert RegisterMap.from_json(data) == regs
    with pytest.raises(ValueError, match="not a spinal-hw register map"):
        RegisterMap.from_json({"format": "other"})
    with pytest.raises(ValueError, match="format version 99"):
        RegisterMap.from_json({**data, "version": 99})


def test_c_header_compiles_and_its_macros_are_the_table(hw, tmp_path):
    regs = register_map(hw, DIGEST, "p0")
    (tmp_path / "p0_regs.h").write_text(regs.c_header())
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "p0_regs.h"\nint main(void) {\n'
        '  printf("%u %u %u %u %u %u %s\\n", P0_MAGIC, P0_REG_CYCLES, '
        'P0_REG_SPIKE_COUNTS(1, 2), P0_REG_SAT_MEMBRANE(3), P0_STATUS_DONE, '
        'P0_TOKEN_WORDS, P0_CONTENT_HASH);\n  return 0;\n}\n')
    subprocess.run(["gcc", "-Wall", "-Werror", "-o", str(tmp_path / "m"),
                    str(tmp_path / "main.c")], check=True, cwd=tmp_path)
    out = subprocess.run([str(tmp_path / "m")], capture_output=True, text=True,
                         check=True).stdout.split()
    done = next(f for f in regs["STATUS"].fields if f.name == "DONE")
    assert out == [str(MAGIC), str(regs["CYCLES"].offset), str(regs["SPIKE_COUNTS_1_2"].offset),
                   str(regs["SAT_MEMBRANE_3"].offset), str(1 << done.lsb),
                   str(regs["TOKEN_WORDS"].value), DIGEST]


def test_markdown_lists_every_register_and_docs_registers_is_the_compact_map(hw):
    regs = register_map(hw, DIGEST, "p0")
    text = regs.markdown()
    for r in regs.registers:
        assert f"| `0x{r.offset:03x}` | `{r.name}` |" in text
    # docs/registers.md is `make rtl`'s copy of the compact shell's map.
    committed = (ROOT / "rtl" / "compact_axi" / "spinal_regs.md").read_text()
    assert (ROOT / "docs" / "registers.md").read_text() == committed


@pytest.mark.filterwarnings("ignore:.*created but never used")
def test_the_shell_refuses_a_register_it_does_not_implement(hw):
    regs = register_map(hw, DIGEST)
    extra = Register("FAN_SPEED", regs.registers[-1].offset + 4, "ro", "control", "fan")
    odd = RegisterMap(regs.prefix, regs.top, regs.content_hash, (*regs.registers, extra),
                      regs.addr_bits)
    with pytest.raises(ValueError, match="no register 'FAN_SPEED'"):
        Fragment.get(AxiShell(hw, odd), None)


@pytest.fixture(scope="module")
def external_hw():
    art = untrained_artifact(load_config(CONFIGS / "compact.yaml"))
    return HardwareParams.from_artifact(art, ArrayConfig(columns=16, weight_budget_kbit=1,
                                                         external_bus_bits=128))


def test_external_weights_add_the_axi_master_registers_in_every_rendering(hw, external_hw):
    regs = register_map(external_hw, DIGEST, "x3", axi_max_burst=16, axi_outstanding=5)
    assert regs["AXI_DATA_BITS"].value == 128
    # 16 columns of 8-bit weights: one 128-bit beat, 16 bytes a row.
    assert regs["AXI_ROW_BYTES"].value == 16 == external_hw.beats_per_row * 16
    assert regs["AXI_MAX_BURST"].value == 16 and regs["AXI_OUTSTANDING"].value == 5
    assert regs["WEIGHT_PLACEMENT"].value == 1
    assert [(f.name, f.lsb) for f in regs["STATUS"].fields][-2:] == [("ACTIONS_CUT", 4),
                                                                        ("ERR_AXI_READ", 5)]
    for name in ("WEIGHT_BASE_LO", "WEIGHT_BASE_HI", "AXI_READ_ERRORS"):
        assert regs[name].offset < 0x40      # in the control block, before the parameters
    header, md = regs.c_header(), regs.markdown()
    assert "#define X3_AXI_MAX_BURST 16u" in header and "X3_STATUS_ERR_AXI_READ" in header
    assert "`AXI_READ_ERRORS`" in md and "`ERR_AXI_READ`" in md
    assert RegisterMap.from_json(json.loads(json.dumps(regs.to_json()))) == regs
    # The default outstanding covers the rows the core keeps in flight (latency 8, 1 beat).
    assert register_map(external_hw, DIGEST)["AXI_OUTSTANDING"].value == (8 + 3) * 2
    # On-chip designs have none of it.
    on_chip = register_map(hw, DIGEST)
    assert not any(r.name.startswith("AXI_") or r.name.startswith("WEIGHT_BASE")
                   for r in on_chip.registers)
    assert "ERR_AXI_READ" not in [f.name for f in on_chip["STATUS"].fields]


def test_the_shell_builds_its_read_master_from_the_map(external_hw):
    regs = register_map(external_hw, DIGEST, axi_max_burst=3, axi_outstanding=7)
    shell = AxiShell(external_hw, regs)
    assert (shell.master_params.max_burst, shell.master_params.outstanding) == (3, 7)
    assert shell.master_params.row_bytes == regs["AXI_ROW_BYTES"].value
    Fragment.get(shell, None)            # elaborates with the master wired in


@pytest.mark.parametrize("kw, message", [
    ({"axi_max_burst": 0}, "AXI4 max burst: 0 beats; expected 1..256"),
    ({"axi_outstanding": 300}, "AXI4 outstanding reads: 300; expected 1..256"),
])
def test_bad_read_master_parameters_are_refused(external_hw, kw, message):
    from spinal_hw.errors import InputError

    with pytest.raises(InputError, match=message):
        register_map(external_hw, DIGEST, **kw)


def test_a_bit_serial_design_says_so_in_a_pe_register_a_multiplying_one_has_none(hw):
    """The ``PE`` register exists where the PEs are bit-serial, so that a multiplying
    design's map stays what it was; the driver rebuilds the device's array from the map
    (``device_hardware``) to the same topology either way."""
    from spinal_hw.shell.weights import device_hardware, topology_hash

    serial = HardwareParams.from_artifact(hw.artifact, ArrayConfig(columns=16,
                                                                   pe="bit_serial"))
    assert "PE" not in register_map(hw, DIGEST)
    regs = register_map(serial, DIGEST)
    assert regs["PE"].value == 1 and regs["PE"].access == "ro"
    for design in (hw, serial):
        params = {r.name: r.value for r in register_map(design, DIGEST).registers
                  if r.value is not None}
        rebuilt = device_hardware(design.artifact, params)
        assert rebuilt.array.pe == design.array.pe
        assert topology_hash(rebuilt) == topology_hash(design)
    assert topology_hash(serial) != topology_hash(hw)
