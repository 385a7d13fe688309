"""Base error of the toolkit.

Each module raises its own subclass whose message names the file or input and
what is wrong; the command line catches :class:`FloorcalError` and prints its
message as one line.
"""


class FloorcalError(Exception):
    """An input the toolkit cannot use; the message says which and why."""


def os_reason(err: OSError) -> str:
    """Why a file could not be opened, in the few words an error line ends with."""
    if isinstance(err, FileNotFoundError):
        return "no such file"
    if isinstance(err, IsADirectoryError):
        return "it is a directory"
    return str(err.strerror or err)
