"""User-facing errors.

Every error a user can cause (a bad file, key, field or shape) is raised as a
:class:`SpinalError` whose message is one line naming the file, key or field and what was
expected. The CLI prints it and exits with status 2; nothing else is caught there, so a
traceback always means a bug in the tool, never in the input.
"""

from __future__ import annotations


class SpinalError(Exception):
    """A problem with the user's input, reported as one line and exit status 2."""


class ConfigError(SpinalError):
    """A YAML configuration that is malformed or inconsistent."""


class CheckpointError(SpinalError):
    """A state_dict with missing, unexpected, mis-shaped or non-finite tensors."""


class ArtifactError(SpinalError):
    """A quantised artifact that is missing, corrupt or inconsistent with its manifest."""


class QuantizationError(SpinalError):
    """Trained values that the configured fixed-point formats cannot hold."""


class InputError(SpinalError):
    """Latents, vectors or result files of the wrong shape or type."""


class DatasetError(SpinalError):
    """A recorded dataset (LeRobot layout) with a missing file, column, statistic or video."""


class SimulatorError(SpinalError):
    """A simulator that is missing, broken, failed to build a design or ran past its timeout."""


class OutputError(SpinalError):
    """An output path that would replace something the command did not write (a foreign
    directory, a regular file where a directory goes, the working directory)."""


class EstimateError(SpinalError):
    """A missing or failing synthesis / place-and-route tool, or an unknown family/device."""


class CalibrationError(SpinalError):
    """A missing or malformed resource-model calibration file."""


class SizingError(SpinalError):
    """No array shape meets the budget on the device; names the binding constraint."""


def one_line(what: object) -> str:
    """``what`` (a message or an exception) as one line: whitespace folded, and an exception
    without a message named by its type."""
    text = str(what)
    if not text and isinstance(what, BaseException):
        text = type(what).__name__
    return " ".join(text.split())
