"""Exceptions raised by cvtinfer.

They subclass built-ins so that ``except ValueError`` keeps working; the CLI turns
:class:`CvtinferError` into one line on stderr and exit status 2.
"""

from __future__ import annotations

import os

__all__ = ["CvtinferError", "InputError", "NetworkError", "LibraryError"]


class CvtinferError(Exception):
    """Base class of every error cvtinfer raises on purpose.

    Parameters
    ----------
    message : str
        What is wrong and, where possible, what to do about it.
    path : str or os.PathLike, optional
        The file the error is about; it is prefixed to the message.
    """

    #: longest message kept; longer ones (e.g. a decoder's dump of a corrupt header) are cut
    MAX_MESSAGE = 600

    def __init__(self, message: str, *, path: str | os.PathLike | None = None):
        self.path = None if path is None else os.fspath(path)
        # one line, bounded: messages embed third-party exception texts, which may hold
        # newlines or kilobytes of a corrupt header (found by tests/test_fuzz_readers.py)
        message = " ".join(str(message).split())
        if len(message) > self.MAX_MESSAGE:
            message = message[: self.MAX_MESSAGE - 3] + "..."
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path else message)


class InputError(CvtinferError, ValueError):
    """An input file or array cannot be used (unreadable, wrong kind, degenerate)."""


class NetworkError(InputError):
    """A polygon network is malformed (bad indices, non-finite vertices, self-intersections)."""


class LibraryError(CvtinferError, ValueError):
    """A calibration library is missing, unknown or inconsistent."""
