"""spinal-hw: hardware/software co-design toolkit for the NeuroVLA spinal processor.

The package root imports nothing heavy: :mod:`spinal_hw.config` is the root of the
dependency graph (torch policy -> quantiser and golden model -> generator -> simulators ->
runtime and CLI) and every layer may import it without pulling in Amaranth or torch.
"""

__version__ = "0.1.0"
