"""numba's ``njit``, compiled lazily, with its on-disk cache kept in the user's cache directory.

**Lazy.** Decorating a function imports nothing: :func:`njit` returns a :class:`Kernel` that
creates the numba dispatcher (importing numba, loading or compiling the code) on its first call.
A kernel that calls another one sees a real dispatcher (numba is taught to type a Kernel as its
dispatcher), so ``import sim`` and ``cvtinfer --help`` never pay for numba.

**Cache location.**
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
import functools
import os
import tempfile
from pathlib import Path

__all__ = ["njit", "Kernel", "cache_root", "generated_dir"]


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


def generated_dir() -> Path:
    """Where the simulator writes the step loops it generates (:mod:`sim.engine.compose`).

    Beside numba's cache: under ``$NUMBA_CACHE_DIR`` when set, else the user cache folder, else
    the temporary folder.
    """
    candidates = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        candidates.append(Path(os.environ["NUMBA_CACHE_DIR"]) / "cvtinfer-generated")
    root = cache_root()
    if root is not None:
        candidates.append(root.parent / "generated")
    candidates.append(Path(tempfile.gettempdir()) / f"cvtinfer-generated-{os.getuid() if hasattr(os, 'getuid') else 0}")
    for folder in candidates:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tempfile.TemporaryFile(dir=folder).close()
            return folder
        except OSError:
            continue
    raise OSError("no writable folder for the simulator's generated kernels (set NUMBA_CACHE_DIR)")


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


class Kernel:
    """A numba kernel compiled on first use (see the module docstring).

    Calling it, or reading a dispatcher attribute (``signatures``, ``py_func`` ...), creates the
    dispatcher; :attr:`dispatcher` gives it directly.
    """

    def __init__(self, func, options: dict, cache: bool):
        self.py_func = func
        self._jit_options = dict(options)
        self._jit_cache = bool(cache)
        self._jit_dispatcher = None
        functools.update_wrapper(self, func)

    @property
    def dispatcher(self):
        """The numba dispatcher (created, and numba imported, on first access)."""
        if self._jit_dispatcher is None:
            import numba

            _teach_numba()
            d = numba.njit(**self._jit_options)(self.py_func)
            if self._jit_cache:
                with _cache_dir():
                    d.enable_caching()
            self._jit_dispatcher = d
        return self._jit_dispatcher

    def __call__(self, *args, **kwargs):
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name):
        if name.startswith("__") or name.startswith("_jit_"):
            raise AttributeError(name)
        return getattr(self.dispatcher, name)

    def __repr__(self) -> str:
        return f"<sim.jit.Kernel {self.py_func.__module__}.{self.py_func.__qualname__}>"


_taught = False


def _teach_numba() -> None:
    """Let numba type a :class:`Kernel` found as a global inside another kernel as its dispatcher."""
    global _taught
    if _taught:
        return
    from numba.core import types
    from numba.extending import typeof_impl

    @typeof_impl.register(Kernel)
    def _typeof_kernel(val, c):
        return types.Dispatcher(val.dispatcher)

    _taught = True


def njit(*args, **options):
    """``numba.njit``, lazily; ``cache=True`` writes to :func:`cache_root`; same options."""
    cache = options.pop("cache", False)

    def wrap(func):
        return Kernel(func, options, cache)

    if args and callable(args[0]) and len(args) == 1 and not options:
        return wrap(args[0])
    if args:
        raise TypeError("sim.jit.njit takes the function, or keyword options only")
    return wrap
