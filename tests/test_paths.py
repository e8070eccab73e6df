"""Where the tool finds its shipped data and keeps its caches (:mod:`spinal_hw.paths`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from spinal_hw import paths
from spinal_hw.config import load_config
from spinal_hw.errors import ConfigError

PACKAGE = Path(paths.__file__).resolve().parent


def test_the_shipped_data_is_package_data_of_spinal_hw():
    assert paths.CONFIGS.resolve() == PACKAGE / "configs"
    for path in (paths.CONFIGS / "compact.yaml", paths.DEVICES_FILE, paths.CALIBRATION_FILE,
                 paths.ENERGY_DIR / "xilinx7.yaml", paths.ENERGY_DIR / "ecp5.yaml",
                 paths.ENERGY_DIR / "ice40.yaml",
                 paths.MAPPINGS_DIR / "spinal_arm7_pick_place.yaml", paths.POLICY,
                 paths.SAMPLE / "meta" / "info.json"):
        assert path.is_file(), path
    assert paths.bundled_configs() == ["compact", "neurovla_libero"]


@pytest.mark.parametrize("name", ["compact", "compact.yaml"])
def test_a_shipped_config_is_named_by_its_name(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert paths.config_path(name) == paths.CONFIGS / "compact.yaml"
    assert load_config(name) == load_config(paths.CONFIGS / "compact.yaml")


def test_a_file_of_that_name_or_a_path_with_a_folder_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "compact.yaml").write_text("array:\n  columns: 2\n")
    assert paths.config_path("compact.yaml") == Path("compact.yaml")
    assert load_config("compact.yaml").array.columns == 2
    assert paths.config_path("sub/compact") == Path("sub/compact")
    assert paths.config_path("devices") == Path("devices")  # a table, not a config


@pytest.mark.parametrize("name", ["compact", "compact.yaml"])
def test_a_directory_of_a_shipped_configs_name_does_not_shadow_it(name, tmp_path,
                                                                  monkeypatch):
    """`mkdir compact; latents --config compact` said 'compact: cannot read config (Is a
    directory)': a directory is no config file."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).mkdir()
    assert paths.config_path(name) == paths.CONFIGS / "compact.yaml"
    assert load_config(name) == load_config(paths.CONFIGS / "compact.yaml")
    # With no shipped config of the name either, the error names what was typed.
    (tmp_path / "mine").mkdir()
    with pytest.raises(ConfigError, match=r"^mine: cannot read config \("):
        load_config("mine")


def test_an_unknown_config_name_is_one_line_naming_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"^nonesuch: cannot read config \("):
        load_config("nonesuch")


def test_caches_live_under_spinal_hw_cache_else_the_platform_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SPINAL_HW_CACHE", str(tmp_path / "c"))
    assert paths.cache_dir("sim") == tmp_path / "c" / "sim"
    monkeypatch.delenv("SPINAL_HW_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert paths.cache_dir("gen") == tmp_path / "xdg" / "spinal-hw" / "gen"
    # the XDG spec ignores a relative $XDG_CACHE_HOME
    monkeypatch.setenv("XDG_CACHE_HOME", "relative")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert paths.cache_dir() == tmp_path / "home" / ".cache" / "spinal-hw"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert paths.cache_dir("estimate") == tmp_path / "home" / ".cache" / "spinal-hw" / "estimate"
    assert not (tmp_path / "home").exists()  # named, not created


def test_the_generated_verilog_and_simulator_caches_follow(tmp_path, monkeypatch):
    from sim.runner import default_cache_dir
    from spinal_hw.generate import _cache_root

    monkeypatch.delenv("SPINAL_SIM_CACHE", raising=False)
    monkeypatch.delenv("SPINAL_GEN_CACHE", raising=False)
    monkeypatch.setenv("SPINAL_HW_CACHE", str(tmp_path))
    assert default_cache_dir() == tmp_path / "sim"
    assert _cache_root() == tmp_path / "gen"
