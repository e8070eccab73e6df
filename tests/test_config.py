"""The parameter object: YAML loading and validation with one-line messages."""

from __future__ import annotations

import pytest

from spinal_hw.config import Config, NetworkConfig, NumericsConfig, load_config
from spinal_hw.errors import ConfigError

from .conftest import CONFIGS


def write(tmp_path, text):
    path = tmp_path / "cfg.yaml"
    path.write_text(text)
    return path


def test_committed_configs_load_and_are_complete():
    compact = load_config(CONFIGS / "compact.yaml")
    libero = load_config(CONFIGS / "neurovla_libero.yaml")
    assert compact.network.complete and libero.network.complete
    up = libero.network
    assert (up.d_in, up.hidden, up.blocks, up.integrator, up.d_out, up.timesteps) == (
        768, 1536, 2, 1536, 7, 4)


def test_defaults_without_a_file():
    assert load_config(None) == Config()


def test_unknown_field_is_named_with_its_file(tmp_path):
    path = write(tmp_path, "numerics:\n  weigth_bits: 8\n")
    with pytest.raises(ConfigError, match=r"cfg\.yaml: unknown field 'numerics\.weigth_bits'"):
        load_config(path)


def test_unknown_section_is_named(tmp_path):
    with pytest.raises(ConfigError, match="unknown section 'numeric'"):
        load_config(write(tmp_path, "numeric: {}\n"))


@pytest.mark.parametrize("text, message", [
    ("numerics:\n  weight_bits: 1\n", r"numerics\.weight_bits must be in \[2, 16\], not 1"),
    ("numerics:\n  weight_bits: eight\n", r"numerics\.weight_bits must be an integer"),
    ("network:\n  timesteps: 0\n", r"network\.timesteps must be in \[1, 64\], not 0"),
    ("network:\n  residual: 3\n", r"network\.residual must be true or false"),
    ("network:\n  hidden: -4\n", r"network\.hidden must be >= 1, not -4"),
    ("numerics:\n  input_clip_percentile: 20\n", r"input_clip_percentile must be a number"),
    ("array:\n  dataflow: systolic\n", r"array\.dataflow must be one of broadcast, "
                                       r"row_parallel, not 'systolic'"),
    ("array:\n  weight_budget_kbit: -1\n", r"array\.weight_budget_kbit must be a finite "
                                          r"number >= 0 or null \(unlimited\), not -1"),
    # Infinity would be written to the manifest and the summaries as Infinity, not JSON.
    ("array:\n  weight_budget_kbit: .inf\n", r"array\.weight_budget_kbit must be a finite "
                                            r"number >= 0 or null \(unlimited\), not inf"),
    ("array:\n  weight_budget_kbit: .nan\n", r"array\.weight_budget_kbit .* not nan"),
    ("array:\n  external_latency: 1\n", r"array\.external_latency must be in \[2, 1024\]"),
    ("array:\n  columns: 48\n  neuron_share: 5\n", r"array\.neuron_share must divide "
                                                   r"array\.columns \(48\), not 5"),
    ("array:\n  neuron_share: 0\n", r"array\.neuron_share must be in \[1, 4096\], not 0"),
    ("array:\n  pe: serial\n", r"array\.pe must be one of multiply, bit_serial, not 'serial'"),
    ("array:\n  pe: 1\n", r"array\.pe must be one of multiply, bit_serial, not 1"),
    ("runtime:\n  cortex_every: 0\n", r"runtime\.cortex_every must be >= 1, not 0"),
    ("policy:\n  cortex_hidden: 30\n", r"policy\.cortex_hidden must be a multiple of "
                                       r"policy\.cortex_heads \(4\), not 30"),
])
def test_invalid_values_give_one_line_messages(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message) as info:
        load_config(write(tmp_path, text))
    assert "\n" not in str(info.value)


def test_bad_yaml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not valid YAML at line"):
        load_config(write(tmp_path, "network: [\n"))
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "absent.yaml")


def test_config_is_frozen():
    with pytest.raises(AttributeError):
        NumericsConfig().weight_bits = 4


def test_reconcile_fills_unknown_and_rejects_contradictions():
    net = NetworkConfig(hidden=16)
    filled = net.reconcile({"d_in": 8, "hidden": 16}, "ckpt.pt")
    assert filled.d_in == 8
    message = r"network\.hidden is 16 in the config but 32 in ckpt\.pt"
    with pytest.raises(ConfigError, match=message):
        net.reconcile({"hidden": 32}, "ckpt.pt")


def test_round_trip_through_dict():
    from spinal_hw.config import config_from_dict

    cfg = load_config(CONFIGS / "compact.yaml")
    assert config_from_dict(cfg.to_dict(), "dict") == cfg


@pytest.mark.parametrize("text, message", [
    ("network: 0\n", r"cfg\.yaml: section 'network' must be a mapping of fields, not 0"),
    ("network: []\n", r"cfg\.yaml: section 'network' must be a mapping of fields, not \[\]"),
    ("train: ''\n", r"cfg\.yaml: section 'train' must be a mapping of fields, not ''"),
    ("network:\n  hidden: 0\n", r"cfg\.yaml: network\.hidden must be >= 1, not 0"),
    ("network:\n  d_out: 2.5\n", r"cfg\.yaml: network\.d_out must be an integer, not 2\.5"),
    ("network:\n  blocks: -1\n", r"cfg\.yaml: network\.blocks must be >= 0, not -1"),
])
def test_a_section_or_field_of_the_wrong_kind_is_named(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message) as info:
        load_config(write(tmp_path, text))
    assert "\n" not in str(info.value)


def test_empty_sections_mean_the_defaults(tmp_path):
    assert load_config(write(tmp_path, "network:\ntrain: null\n")) == Config()


def test_a_key_given_twice_is_refused_naming_key_and_lines(tmp_path):
    text = "network:\n  hidden: 16\n  d_in: 8\n  hidden: 32\n"
    with pytest.raises(ConfigError, match=r"cfg\.yaml: config has a duplicate key 'hidden' at "
                                          r"line 4 \(first given at line 2\)"):
        load_config(write(tmp_path, text))
    with pytest.raises(ConfigError, match=r"duplicate key 'network' at line 3"):
        load_config(write(tmp_path, "network: {}\nnumerics: {}\nnetwork: {}\n"))
    # the same key in two different mappings is not a duplicate; a "<<" merge may be overridden
    from spinal_hw.config import read_yaml

    merged = "a: &n {hidden: 16, d_in: 8}\nb: {<<: *n, hidden: 32}\nc: {hidden: 16}\n"
    assert read_yaml(write(tmp_path, merged), "config")["b"] == {"hidden": 32, "d_in": 8}


def test_a_yaml_file_read_again_is_its_new_text_and_each_reader_gets_its_own_copy(tmp_path):
    """Parses are shared between reads of the same text (`spinal-hw size` reads the energy
    coefficients once per design point), never between texts, and never aliased."""
    from spinal_hw.config import read_yaml

    path = write(tmp_path, "a: {b: [1, 2]}\n")
    first = read_yaml(path, "config")
    first["a"]["b"].append(3)
    assert read_yaml(path, "config") == {"a": {"b": [1, 2]}}
    path.write_text("a: {b: [4, 2]}\n")   # the same size, at once
    assert read_yaml(path, "config") == {"a": {"b": [4, 2]}}
    path.write_text("a: {b: [4, 2]\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        read_yaml(path, "config")
    with pytest.raises(ConfigError, match="not valid YAML"):
        read_yaml(path, "config")


def test_a_config_that_is_not_utf8_is_named(tmp_path):
    path = tmp_path / "cfg.yaml"
    path.write_bytes(b"network:\n  hidden: 16 # \xe9t\xe9\n")
    with pytest.raises(ConfigError, match=r"cfg\.yaml: config is not UTF-8 text \(byte 0xe9 at "
                                          r"offset 24\)") as info:
        load_config(path)
    assert "\n" not in str(info.value)


def test_a_clock_below_one_khz_is_refused():
    # The shell's CLOCK_KHZ register counts whole kHz: at 0.0004 MHz it read 0, and the
    # driver's load_weights(artifact) rebuilt the device's array at clock_mhz = 0, a
    # ConfigError. 1 kHz is the least clock a register can hold.
    from spinal_hw.config import ArrayConfig

    with pytest.raises(ConfigError, match=r"array\.clock_mhz must be a number in "
                                          r"\[0\.001, 1000\].*whole kHz\), not 0\.0004"):
        ArrayConfig(clock_mhz=0.0004)
    assert ArrayConfig(clock_mhz=0.001).clock_mhz == 0.001


def test_the_pe_kind_loads_from_yaml_and_from_a_dict(tmp_path):
    from spinal_hw.config import PE_KINDS, ArrayConfig, config_from_dict

    assert PE_KINDS == ("multiply", "bit_serial") and ArrayConfig().pe == "multiply"
    cfg = load_config(write(tmp_path, "array: {pe: bit_serial, columns: 8}\n"))
    assert cfg.array.pe == "bit_serial" and cfg.array.columns == 8
    assert config_from_dict(cfg.to_dict(), "dict") == cfg
    assert cfg.to_dict()["array"]["pe"] == "bit_serial"
    assert load_config(write(tmp_path, "array: {pe: multiply}\n")) == Config()
    with pytest.raises(ConfigError, match=r"^d\.yaml: array\.pe must be one of multiply, "
                                          r"bit_serial, not 'Bit_Serial'$"):
        config_from_dict({"array": {"pe": "Bit_Serial"}}, "d.yaml")
    with pytest.raises(ConfigError, match=r"array\.pe must be one of multiply, bit_serial, "
                                          r"not None"):
        ArrayConfig(pe=None)


@pytest.mark.parametrize("text, message", [
    ("network: 2001-13-45\n", r"not valid YAML \(month must be in 1\.\.12\)$"),
    ("network:\n  d_in: " + "9" * 5000 + "\n",
     r"not valid YAML \(Exceeds the limit \(4300 digits\) for integer string conversion: "
     r"value has 5000 digits\)$"),
])
def test_a_scalar_yaml_cannot_build_is_a_config_error(tmp_path, text, message):
    """A date that is no date (2001-13-45) or an integer of more digits than Python reads
    ended in "internal error: ValueError", exit 3, for every YAML file read (configs,
    mappings, the device and energy tables). A one-line ConfigError naming the file now."""
    with pytest.raises(ConfigError, match=message) as info:
        load_config(write(tmp_path, text))
    assert "\n" not in str(info.value) and "set_int_max_str_digits" not in str(info.value)


def test_a_file_that_is_no_mapping_is_quoted_short(tmp_path):
    """`--config /etc/passwd` parses as one long string, which the refusal quoted whole:
    a line of kilobytes. It is cut to 60 characters."""
    text = "".join(f"user{i}:x:{i}:{i}::/home/user{i}:/bin/sh\n" for i in range(200))
    with pytest.raises(ConfigError, match=r"top level must be a mapping of sections, not "
                                          r"'user0:x:0:0::/home/user0:/bin/sh user1:x:1:1::/home/"
                                          r"user\.\.\.$") as info:
        load_config(write(tmp_path, text))
    assert len(str(info.value)) < len(str(tmp_path)) + 140
    with pytest.raises(ConfigError, match=r"section 'array' must be a mapping of fields, not "
                                          r"\[0, 1, 2, .*\.\.\.$"):
        load_config(write(tmp_path, f"array: {list(range(1000))}\n"))
