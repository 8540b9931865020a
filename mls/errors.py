"""The root of mls's named exceptions: the CLI prints any of them as one line and exits non-zero.

Each module defines its own subclass (ConfigError, BagError, ...) whose message names the file,
key, topic or device concerned.
"""


class MlsError(Exception):
    """A problem a user can act on (bad input, missing file, unreachable device)."""
