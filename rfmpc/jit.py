"""Compiled kernels of the hot path: numba (default) or the numpy implementation they are tested against.

The per-tick work (linearization and condensed QP assembly, the SRB plant's integrator, leg control,
the estimator) has two implementations: plain numpy, readable and kept as the oracle, and numba
kernels compiled on first use and cached on disk (``cache=True``), which the control loop uses by
default. Tests run both and compare them.

Which one a component uses is read when it is built (or, for a free function, when it is called)::

    from rfmpc import jit
    with jit.kernels("numpy"):
        env = PantherEnv(...)  # the oracle everywhere inside

The environment variable ``RFMPC_KERNELS=numpy`` sets the default for a whole process.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import numba

from rfmpc.errors import ConfigError

KERNEL_BACKENDS = ("numba", "numpy")


def _checked(name: str) -> str:
    if name not in KERNEL_BACKENDS:
        raise ConfigError(f"kernel backend must be one of {KERNEL_BACKENDS}, got {name!r}")
    return name


_backend = _checked(os.environ.get("RFMPC_KERNELS", "numba"))


def backend() -> str:
    """The kernel backend in force: "numba" or "numpy"."""
    return _backend


def compiled() -> bool:
    """True when the compiled kernels are in force."""
    return _backend == "numba"


@contextlib.contextmanager
def kernels(name: str) -> Iterator[None]:
    """Use kernel backend ``name`` ("numba" or "numpy") for what is built or called inside."""
    global _backend
    previous, _backend = _backend, _checked(name)
    try:
        yield
    finally:
        _backend = previous


def njit(function=None, *, reassociate: bool = False):
    """numba's ``njit`` as the package uses it: cached on disk, no fast-math by default.

    ``reassociate=True`` lets LLVM reorder floating-point sums and fuse multiply-adds (numba's
    ``fastmath={"reassoc", "contract"}``), which vectorises the dot products of the dense linear
    algebra kernels (about twice as fast on a Cholesky factorisation here). Their results then
    differ from the numpy oracle's in the last bits, and the same machine still gives the same bits
    for the same data. Use it only where no decision hangs on the exact order of an operation.

    numba keys its cache on the kernel's own source file: after changing a constant or a kernel
    that a kernel takes from another module, or these flags, delete the cached ``*.nbi``/``*.nbc``
    files in ``__pycache__``.
    """
    options = {"cache": True, "nogil": True, "fastmath": {"reassoc", "contract"} if reassociate else False}
    if function is None:
        return numba.njit(**options)
    return numba.njit(**options)(function)
