"""Compile C sources into a shared library, cached by a hash of everything that affects it.

The one compile helper of every package (aphi_control: CasADi-generated derivative code, the
direct HPIPM extension, the fused RTI kernel; aphi_control and aphi_sim: the 1 kHz kernels of the
in-process loop, :func:`load_kernel`).  Compilation happens on first use, never inside a control
loop: the objects that use a library build it in their constructor.  The cache lives in ``$APHI_CACHE_DIR`` (default ``$XDG_CACHE_HOME/aphi`` or
``~/.cache/aphi``); each library sits in ``<cache>/<tag>-<hash>/lib<tag>.so``.  Parallel
processes may build the same library at once: each compiles into a private temporary file and
renames it into place atomically.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Mapping, Sequence

from aphi_base.errors import SolverBuildError

DEFAULT_CFLAGS = ("-O3", "-march=native", "-fPIC", "-shared", "-std=c99")


def cache_dir() -> Path:
    """The compiled-code cache folder (created if missing)."""
    env = os.environ.get("APHI_CACHE_DIR")
    if env:
        root = Path(env)
    else:
        root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "aphi"
    root.mkdir(parents=True, exist_ok=True)
    return root


def compiler() -> str:
    """The C compiler: ``$CC`` or ``gcc``."""
    return os.environ.get("CC", "gcc")


def _compiler_version(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise SolverBuildError(f"C compiler '{cc}' not usable: {exc}") from exc
    return out.stdout.splitlines()[0] if out.stdout else cc


def compile_shared_library(
    sources: Mapping[str, str],
    *,
    tag: str,
    include_dirs: Sequence[str | os.PathLike] = (),
    library_dirs: Sequence[str | os.PathLike] = (),
    libraries: Sequence[str] = (),
    rpaths: Sequence[str | os.PathLike] = (),
    cflags: Sequence[str] = DEFAULT_CFLAGS,
    extra_hash: str = "",
) -> Path:
    """Compile ``sources`` ({file name: C text}) into ``lib<tag>.so`` and return its path.

    The cache key hashes the sources, flags, include/library folders, libraries, rpaths, the
    compiler version and ``extra_hash``; an existing library with that key is reused.
    Raises SolverBuildError with the compiler output on failure.
    """
    cc = compiler()
    h = hashlib.sha256()
    for name in sorted(sources):
        h.update(name.encode())
        h.update(sources[name].encode())
    for item in (cflags, include_dirs, library_dirs, libraries, rpaths):
        h.update(repr([str(x) for x in item]).encode())
    h.update(_compiler_version(cc).encode())
    h.update(extra_hash.encode())
    key = h.hexdigest()[:16]
    folder = cache_dir() / f"{tag}-{key}"
    lib = folder / f"lib{tag}.so"
    if lib.is_file():
        return lib
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        paths = []
        for name, text in sources.items():
            p = Path(tmp) / name
            p.write_text(text)
            if name.endswith(".c"):
                paths.append(str(p))
        out_tmp = Path(tmp) / f"lib{tag}.so"
        cmd = [cc, *cflags, *[f"-I{d}" for d in include_dirs], "-o", str(out_tmp), *paths]
        cmd += [f"-L{d}" for d in library_dirs]
        cmd += [f"-Wl,-rpath,{d}" for d in rpaths]
        cmd += [f"-l{name}" for name in libraries] + ["-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise SolverBuildError(f"compiling {tag} failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")
        for name, text in sources.items():  # keep the sources next to the library for inspection
            (folder / name).write_text(text)
        os.replace(out_tmp, lib)
    return lib


#: Whether the exact C kernels of the 1 kHz path and of the reference horizon run (``APHI_C_KERNELS=0``
#: in the environment: their Python twins instead, for A/B measurements; the modules that use them
#: copy this at import, tests switch their copy).
C_KERNELS = os.environ.get("APHI_C_KERNELS", "1") != "0"

#: Flags of the scalar kernels that must reproduce Python's float arithmetic bit for bit: no
#: contraction of a * b + c into one fused multiply-add (numpy and Python never fuse), no fast math.
EXACT_CFLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off", "-fno-fast-math")


def load_kernel(source: Path, *, tag: str, cflags: Sequence[str] = EXACT_CFLAGS, **kwargs):
    """The ``ctypes.CDLL`` of the C file ``source`` compiled by :func:`compile_shared_library`
    (its text is the cache key: an edited file recompiles); ``kwargs`` go to it."""
    import ctypes

    source = Path(source)
    lib = compile_shared_library({source.name: source.read_text()}, tag=tag, cflags=cflags, **kwargs)
    return ctypes.CDLL(str(lib))


def address(array) -> int:
    """The data address of ``array`` (C-contiguous, kept alive by its owner) for a C kernel."""
    return array.__array_interface__["data"][0]


_addressof, _char_from_buffer = None, None


def data_address(array) -> int:
    """:func:`address` of a C-contiguous array, for a call's arguments: through the buffer
    protocol (``ctypes.c_char.from_buffer``: about a fifth of the cost of ``array.ctypes.data``
    or ``__array_interface__``, which build an object or a dict per call); a read-only array
    through ``ctypes.data``."""
    global _addressof, _char_from_buffer
    if _addressof is None:
        import ctypes

        _addressof, _char_from_buffer = ctypes.addressof, ctypes.c_char.from_buffer
    try:
        return _addressof(_char_from_buffer(array))
    except (TypeError, ValueError, BufferError):  # read-only, empty or not contiguous
        return array.ctypes.data


class PointerCache:
    """A mixin for objects that keep the data addresses of their own arrays for C kernels
    (``_POINTERS``: address attribute -> array attribute, a Python int; ``_CTYPES``: the same as
    a ``ctypes.c_void_p``, which a call passes without conversion): a copy or an unpickled object
    computes them anew (a copied address would point into the original's arrays)."""

    _POINTERS: dict = {}
    _CTYPES: dict = {}
    _DERIVED: tuple = ()
    """Further attributes that :meth:`_cache_pointers` sets (dropped from the pickled state)."""

    def _cache_pointers(self) -> None:
        import ctypes

        for ptr, name in self._POINTERS.items():
            array = getattr(self, name, None)
            setattr(self, ptr, None if array is None else address(array))
        for ptr, name in self._CTYPES.items():
            array = getattr(self, name, None)
            setattr(self, ptr, None if array is None else ctypes.c_void_p(address(array)))

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for key in (*self._POINTERS, *self._CTYPES, *self._DERIVED):
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._cache_pointers()


def clear_cache() -> None:
    """Remove every cached library (the next use recompiles)."""
    shutil.rmtree(cache_dir(), ignore_errors=True)
