"""Exceptions raised by cvtinfer, and the one formatter every error line goes through.

They subclass built-ins so that ``except ValueError`` keeps working; the CLI turns
:class:`CvtinferError` into one line on stderr and exit status 2.

Every message is made one line by :func:`one_line` and every file name shown in it by
:func:`display_path`: a file called ``"a\\nb.tif"`` (or one holding a terminal escape sequence,
or bytes that are not UTF-8) must not print a two-line error or move the cursor.

Examples
--------
>>> str(InputError("not an image", path="odd\\nname.tif"))
'odd\\\\nname.tif: not an image'
>>> one_line("tifffile said:\\n  bad\\tIFD")
'tifffile said: bad IFD'
"""

from __future__ import annotations

import os
import re

__all__ = ["CvtinferError", "InputError", "NetworkError", "LibraryError", "display_path", "one_line",
           "error_line"]

#: longest message kept; longer ones (e.g. a decoder's dump of a corrupt header) are cut
MAX_MESSAGE = 600

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}
# C0/C1 controls, DEL, line/paragraph separators, and the lone surrogates that stand for bytes
# of a file name that are not UTF-8 (os.fsdecode): each prints as a visible escape
_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\ud800-\udfff]")


def _escape(match: re.Match) -> str:
    ch = match.group()
    if ch in _NAMED:
        return _NAMED[ch]
    code = ord(ch)
    if 0xDC80 <= code <= 0xDCFF:  # surrogateescape of a raw byte
        return f"\\x{code - 0xDC00:02x}"
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def display_path(path: str | os.PathLike | bytes) -> str:
    """A file name as shown in messages: control characters and undecodable bytes escaped.

    >>> display_path("a\\x1b[2Jb.tif")
    'a\\\\x1b[2Jb.tif'
    """
    text = os.fsdecode(path) if isinstance(path, bytes) else os.fspath(path)
    return _UNSAFE.sub(_escape, text)


def one_line(text: object, *, limit: int = MAX_MESSAGE) -> str:
    """Free text as one bounded line: whitespace runs become one space, other controls are escaped.

    Messages embed third-party exception texts, which may hold newlines or kilobytes of a
    corrupt header (found by ``tests/test_fuzz_readers.py``); file names should be passed
    through :func:`display_path` first, so that a newline in a name stays visible.
    """
    text = " ".join(str(text).split())
    text = _UNSAFE.sub(_escape, text)
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text


def error_line(exc: BaseException, path: str | os.PathLike | None = None) -> str:
    """The one line a command prints for ``exc`` (without ``error:``), naming ``path`` once.

    Parameters
    ----------
    exc : BaseException
        A :class:`CvtinferError`, an ``OSError`` (its ``filename`` is used) or anything else.
    path : str or os.PathLike, optional
        The input being processed; prefixed unless the message already names it.
    """
    shown = None if path is None else display_path(path)
    if isinstance(exc, CvtinferError):
        msg = str(exc)
    elif isinstance(exc, OSError) and (exc.filename is not None or exc.strerror):
        name = exc.filename if exc.filename is not None else path
        msg = f"{display_path(name)}: {one_line(exc.strerror or exc)}" if name is not None else one_line(exc)
    else:
        msg = one_line(f"unexpected {type(exc).__name__}: {exc} (please report this)")
    if shown and not msg.startswith(shown):
        msg = f"{shown}: {msg}"
    return msg


class CvtinferError(Exception):
    """Base class of every error cvtinfer raises on purpose.

    Parameters
    ----------
    message : str
        What is wrong and, where possible, what to do about it.
    path : str or os.PathLike, optional
        The file the error is about; it is prefixed to the message (escaped, see
        :func:`display_path`). ``self.path`` keeps the name as given.
    """

    MAX_MESSAGE = MAX_MESSAGE

    def __init__(self, message: str, *, path: str | os.PathLike | None = None):
        self.path = None if path is None else (os.fsdecode(path) if isinstance(path, bytes) else os.fspath(path))
        self.message = one_line(message, limit=self.MAX_MESSAGE)
        shown = None if self.path is None else display_path(self.path)
        super().__init__(f"{shown}: {self.message}" if shown else self.message)


class InputError(CvtinferError, ValueError):
    """An input file or array cannot be used (unreadable, wrong kind, degenerate)."""


class NetworkError(InputError):
    """A polygon network is malformed (bad indices, non-finite vertices, self-intersections)."""


class LibraryError(CvtinferError, ValueError):
    """A calibration library is missing, unknown or inconsistent."""
