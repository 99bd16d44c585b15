"""numba's ``njit`` with its on-disk cache kept in the user's cache directory.

numba caches compiled kernels next to their source by default, i.e. inside ``site-packages`` for
an installed package; those files survive ``pip uninstall`` and turn the folder into a namespace
package that shadows a later editable install. Kernels of ``sim`` and ``cvtinfer`` are decorated
with :func:`njit` below instead, which puts their cache under ``$NUMBA_CACHE_DIR`` when the user
set it, else ``$XDG_CACHE_HOME/cvtinfer/numba`` (``~/.cache/cvtinfer/numba``). Other numba code in
the same process keeps numba's own default.

Examples
--------
>>> from sim.jit import njit
>>> @njit  # in a module file, ``@njit(cache=True)`` caches it under cache_root()
... def twice(x):
...     return 2 * x
>>> twice(21)
42
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["njit", "cache_root"]


def cache_root() -> Path | None:
    """The folder cvtinfer's compiled kernels are cached in, or None for numba's default.

    ``None`` when ``NUMBA_CACHE_DIR`` is set (numba then uses it itself) or when the user cache
    folder cannot be written.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    root = Path(base) / "cvtinfer" / "numba"
    try:
        root.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=root).close()
    except OSError:
        return None
    return root


@contextlib.contextmanager
def _cache_dir():
    import numba

    root = cache_root()
    if root is None:
        yield
        return
    old = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = os.fspath(root)  # read when a function's cache is set up, i.e. below
    try:
        yield
    finally:
        numba.config.CACHE_DIR = old


def njit(*args, **options):
    """``numba.njit`` whose ``cache=True`` writes to :func:`cache_root`; same signature."""
    import numba

    cache = options.pop("cache", False)

    def wrap(func):
        dispatcher = numba.njit(**options)(func)
        if cache:
            with _cache_dir():
                dispatcher.enable_caching()
        return dispatcher

    if args and callable(args[0]) and len(args) == 1 and not options:
        return wrap(args[0])
    if args:
        raise TypeError("sim.jit.njit takes the function, or keyword options only")
    return wrap
