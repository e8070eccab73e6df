"""The FPGA integration shell (issue 15): the accelerator as an AXI peripheral.

- :mod:`.regmap`: the one register-map table and its Markdown, C and JSON renderings;
- :mod:`.axi`: :class:`~.axi.AxiShell`, the ``<prefix>_axi`` top (AXI4-Stream tokens and
  actions, the AXI4-Lite register block, ``irq``);
- :mod:`.build`: constraints (XDC, LPF, PCF), the FuseSoC core and its self-checking bench;
- :mod:`.driver`: :class:`~.driver.SpinalDriver`, the host driver over an abstract
  transport, and its memory-mapped transport.
- :mod:`.weights`: loadable weights: the topology hash, another artifact's ``mem/*.hex`` for
  a generated shell (the run-time window is :meth:`~.driver.SpinalDriver.load_weights`).

``spinal-hw generate --shell axi`` (:func:`spinal_hw.generate.generate`) writes them all.
"""
