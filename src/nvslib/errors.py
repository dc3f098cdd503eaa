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


def one_line_warnings() -> None:
    """Show nvslib's own warnings (their text starts with ``nvslib:``) as one line on stderr, not Python's two
    (file and line, then the source line); the command line and the book build call it."""
    import sys
    import warnings

    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if str(message).startswith("nvslib:"):
            print(str(message), file=file or sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)

    warnings.showwarning = show
