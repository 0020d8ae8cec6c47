"""The project's input error, importable with the standard library alone (the runtime reads files too).

:class:`ConfigError`: a configuration or input file is malformed; the message names the file and the key.
"""


class ConfigError(ValueError):
    """A configuration or input file is malformed; the message names file and key."""
