"""The library's error for invalid input: `ConfigError` (a `ValueError`), raised with a
one-line message that names the field and the allowed range (``hphjax.vehicle.errors.ConfigError``
is this class)."""


class ConfigError(ValueError):
    """Invalid vehicle description. The message names the field and the allowed range."""
