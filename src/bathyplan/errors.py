"""Errors that the command line reports as one line and exit code 2."""


class BathyplanError(Exception):
    """A problem with the user's input (file, area, configuration) rather than a bug."""


class DataError(BathyplanError):
    """A bathymetry file is missing, corrupt, of an unknown format or lacks what is needed."""


class AreaError(BathyplanError):
    """A survey area is malformed or not covered by valid data."""


class ConfigError(BathyplanError):
    """A configuration value is out of range or unknown."""
