"""cocotb test modules that prove the simulator backend (:mod:`sim.runner`) end to end.

These run inside a simulator, started by :func:`sim.runner.run`; they are named without the
``test_`` prefix so that pytest never collects them as its own tests.
"""
