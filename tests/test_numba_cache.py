"""numba's cache files never land inside an installed package (issue: they survived
``pip uninstall`` and shadowed a later editable install)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import sim
from cvtinfer.front import _render_kernels, _seg_kernels
from sim.engine import kernels as _kernels
from sim.jit import cache_root, njit

PACKAGES = [Path(sim.__file__).parent, Path(_seg_kernels.__file__).parents[1]]


def _dispatchers(module):
    from sim.jit import Kernel

    return [v.dispatcher for v in vars(module).values() if isinstance(v, Kernel)]


@pytest.mark.parametrize("module", [_kernels, _seg_kernels, _render_kernels], ids=lambda m: m.__name__)
def test_kernel_caches_live_outside_the_packages(module):
    kernels = _dispatchers(module)
    assert kernels, f"no numba kernels found in {module.__name__}"
    root = cache_root()
    for k in kernels:
        path = Path(k._cache._cache_path).resolve()
        for pkg in PACKAGES:
            assert pkg.resolve() not in path.parents, f"{k.__name__} caches into {path}"
        if root is not None:
            assert root.resolve() in path.parents


def test_other_numba_code_keeps_numbas_default(tmp_path):
    import numba

    @njit(cache=True)
    def ours(x):
        return x + 1

    assert ours(1) == 2
    assert numba.config.CACHE_DIR == os.environ.get("NUMBA_CACHE_DIR", "")


def test_a_user_numba_cache_dir_is_respected(tmp_path):
    code = ("from sim.engine import kernels as K; import sys; sys.stdout.write(K.geometry_forces.dispatcher._cache._cache_path)")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=Path(__file__).parents[1], check=True).stdout
    assert Path(out).resolve().is_relative_to(tmp_path.resolve())
