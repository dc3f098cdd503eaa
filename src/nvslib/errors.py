"""Exceptions that carry a message a user can act on.

Every error raised for bad input derives from :class:`NvslibError`, so the CLI can
print its message on one line instead of a traceback.
"""


class NvslibError(Exception):
    """Base class for errors caused by input or environment, not by a bug."""


class DatasetError(NvslibError):
    """A dataset is missing, malformed, or one of its files cannot be read."""


class WeightsError(NvslibError):
    """Published model weights are missing or do not match their checksum."""


class ConfigError(NvslibError, ValueError):
    """An unknown name or an option outside its allowed values."""


class CacheError(NvslibError):
    """The cache folder cannot be written (permissions, a file in the way, a full disk)."""


class DownloadError(NvslibError):
    """A download failed or delivered something other than the published file."""
