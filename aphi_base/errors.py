"""The one error hierarchy of aphi.

Every error subclasses a built-in exception as well, so callers can catch either
(``except ValueError`` catches a :class:`ConfigError`).
"""


class AphiError(Exception):
    """Base class of every error raised by aphi."""


class ConfigError(AphiError, ValueError):
    """A parameter or scenario file is missing a key, has a wrong type or an invalid value.

    The message names the file, the key, the value found and what was expected.
    """

    def __init__(self, source: str, key: str, value: object, expected: str) -> None:
        self.source = source
        self.key = key
        self.value = value
        self.expected = expected
        super().__init__(f"{source}: '{key}' = {value!r}: expected {expected}")


class SolverFailed(AphiError, RuntimeError):
    """A QP or NLP solve failed (status, iteration count and reason in the message)."""


class SolverBuildError(AphiError, RuntimeError):
    """Generating or compiling solver code failed (compiler output in the message)."""


class SensorDataError(AphiError, ValueError):
    """A sensor sample is malformed: non-finite, out of range or of the wrong shape."""


def sample_values(name: str, v, n: int) -> list:
    """The entries of the sensor vector ``v`` (a numpy array or a sequence) as a list;
    SensorDataError naming ``name`` unless there are ``n`` of them."""
    values = v.tolist() if hasattr(v, "tolist") else list(v)
    if len(values) != n:
        raise SensorDataError(f"{name}: expected {n} numbers, got {len(values)}")
    return values
