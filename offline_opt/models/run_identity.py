"""What belongs together: a design's configuration, a run's, a bag's.

``filters.json`` names the configuration it was designed for (``config``) and each bag's
``metadata.yaml`` names its run's (custom data ``et_isolation.run``).  ``etiso sim``, ``analyze`` and
``replay`` refuse to mix them unless told to (``--force``): a design run on the other platform, or
analysed against the other model, gives figures that look like findings and are not.

>>> require_match("filters.json", "omnisens", "the run", "omnisens")
>>> require_match("filters.json", "brs_t360", "the run", "omnisens")
Traceback (most recent call last):
...
offline_opt.errors.ConfigError: filters.json was made for 'brs_t360', the run is 'omnisens': they do not belong together (--force to go on anyway)
"""
from __future__ import annotations

from offline_opt.errors import ConfigError


def require_match(what: str, name: str, other: str, other_name: str, force: bool = False) -> None:
    """Raise ConfigError naming both when two configuration names differ (either empty: nothing to compare)."""
    if name and other_name and name != other_name and not force:
        raise ConfigError(f"{what} was made for {name!r}, {other} is {other_name!r}: they do not belong together "
                          f"(--force to go on anyway)")


def configuration_name(config: str) -> str:
    """The name a configuration argument (a shipped name or a YAML path) resolves to."""
    from offline_opt.models.configuration import load_configuration

    return load_configuration(config).name
