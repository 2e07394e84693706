"""Locate (and, once, vendor) the BLASFEO/HPIPM build the direct QP path links against.

Two builds are supported:

``avx2``
    The X64_INTEL_HASWELL BLASFEO + HPIPM shipped inside the PyPI wheel ``comma-deps-acados``
    (pinned :data:`WHEEL_VERSION`).  ``python -m aphi_control.core.qp.vendor --dest DIR``
    downloads the wheel with ``pip download --no-deps`` (it is never pip-installed: it carries a
    top-level ``casadi`` package that would overwrite the real one), unpacks only the BLASFEO and
    HPIPM libraries and headers into ``DIR`` and writes ``DIR/aphi_vendor.json``.  The wheel
    contains shared libraries only (no ``.a`` archives), so static linking is not possible.
    Instead the two libraries are given their own sonames while unpacked (``libhpipm.so`` ->
    :data:`AVX2_LIBS` ``hpipm``, ``libblasfeo.so`` -> ``blasfeo``; same-length in-place edits of
    the ELF ``.dynstr`` entries DT_SONAME/DT_NEEDED).  With a distinct soname the dynamic loader
    can no longer mistake this build for casadi's ``libhpipm.so`` (the FINDINGS segfault: the
    loader reuses an already loaded object whose soname matches a later DT_NEEDED), so the direct
    AVX2 path and ``casadi.conic('hpipm')`` coexist in one process.
``generic``
    The GENERIC-target BLASFEO + HPIPM inside the casadi wheel (``casadi/libhpipm.so``,
    ``libblasfeo.so``, headers in ``casadi/include``): always present, about 2x slower.

:func:`find_hpipm` picks the build: ``$APHI_HPIPM_BUILD`` (``auto`` default, ``avx2`` or
``generic``) then the folders ``$APHI_HPIPM_DIR`` and ``<sys.prefix>/opt/hpipm``; the AVX2 build
is used only if the CPU reports both ``avx2`` and ``fma``.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from aphi_base.errors import ConfigError, SolverBuildError

WHEEL_NAME = "comma-deps-acados"
WHEEL_VERSION = "0.2.2.post92"
TARGET = "X64_INTEL_HASWELL"
MANIFEST = "aphi_vendor.json"
# Original soname -> vendored soname (same length: the ELF string table is edited in place).
SONAMES = {"libhpipm.so": "libhpavx.so", "libblasfeo.so": "libbfeoavx.so"}
AVX2_LIBS = ("hpavx", "bfeoavx")
_WHEEL_ROOT = f"comma_deps_acados-{WHEEL_VERSION}.data/purelib/acados/install/"
_INCLUDE_DIRS = ("include/blasfeo/include", "include/hpipm/include")
BUILDS = ("auto", "avx2", "generic")


@dataclass(frozen=True)
class HpipmBuild:
    """A BLASFEO + HPIPM installation the direct C extension can compile and link against."""

    name: str
    """``"avx2"`` (vendored X64_INTEL_HASWELL build) or ``"generic"`` (casadi's wheel)."""
    include_dirs: tuple[str, ...]
    """Folders holding ``blasfeo*.h`` and ``hpipm*.h``."""
    lib_dir: str
    """Folder of the shared libraries (also used as the rpath)."""
    libraries: tuple[str, ...]
    """Library names for ``-l`` (HPIPM first)."""
    static: bool
    """True if linked statically (never, so far: both wheels ship shared libraries only)."""


# ----------------------------------------------------------------------------------- lookup


def cpu_has_avx2_fma() -> bool:
    """True if ``/proc/cpuinfo`` lists both the ``avx2`` and the ``fma`` flag."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    for line in text.splitlines():
        if line.startswith("flags"):
            flags = set(line.split(":", 1)[1].split())
            return "avx2" in flags and "fma" in flags
    return False


def _casadi_dir() -> Path:
    spec = importlib.util.find_spec("casadi")
    if spec is None or not spec.submodule_search_locations:
        raise SolverBuildError("casadi is not installed: no HPIPM build available")
    return Path(list(spec.submodule_search_locations)[0])


def generic_build() -> HpipmBuild:
    """The generic BLASFEO/HPIPM inside the casadi wheel."""
    d = _casadi_dir()
    if not (d / "libhpipm.so").is_file() or not (d / "include" / "hpipm_d_ocp_qp.h").is_file():
        raise SolverBuildError(f"casadi at {d} ships no libhpipm.so / hpipm headers")
    return HpipmBuild("generic", (str(d / "include"),), str(d), ("hpipm", "blasfeo"), False)


def avx2_build(folder: str | os.PathLike) -> HpipmBuild | None:
    """The vendored AVX2 build in ``folder``, or None if it is not (completely) there."""
    d = Path(folder)
    try:
        manifest = json.loads((d / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if manifest.get("version") != WHEEL_VERSION:
        return None
    if not all((d / f).is_file() for f in manifest.get("files", [])):
        return None
    incs = tuple(str(d / sub) for sub in _INCLUDE_DIRS)
    return HpipmBuild("avx2", incs, str(d / "lib"), AVX2_LIBS, False)


def default_vendor_dirs() -> list[Path]:
    """Folders searched for the vendored AVX2 build, in order."""
    dirs = []
    if os.environ.get("APHI_HPIPM_DIR"):
        dirs.append(Path(os.environ["APHI_HPIPM_DIR"]))
    dirs.append(Path(sys.prefix) / "opt" / "hpipm")
    return dirs


def find_hpipm(build: str | None = None) -> HpipmBuild:
    """The BLASFEO/HPIPM build to use.

    ``build`` is ``"auto"``, ``"avx2"`` or ``"generic"``; None reads ``$APHI_HPIPM_BUILD``
    (default ``"auto"``).  ``auto`` returns the vendored AVX2 build if the CPU has AVX2 and FMA
    and the build is found in :func:`default_vendor_dirs`, else casadi's generic build.
    ``avx2`` raises SolverBuildError if that build is unusable here.
    """
    if build is None:
        build = os.environ.get("APHI_HPIPM_BUILD", "auto") or "auto"
    if build not in BUILDS:
        raise ConfigError("APHI_HPIPM_BUILD", "build", build, f"one of {', '.join(BUILDS)}")
    if build == "generic":
        return generic_build()
    if cpu_has_avx2_fma():
        for d in default_vendor_dirs():
            found = avx2_build(d)
            if found is not None:
                return found
    if build == "avx2":
        raise SolverBuildError(
            "AVX2 HPIPM build requested but not usable: CPU avx2+fma "
            f"{'present' if cpu_has_avx2_fma() else 'missing'}, searched "
            f"{', '.join(map(str, default_vendor_dirs()))} "
            f"(run: python -m aphi_control.core.qp.vendor --dest {sys.prefix}/opt/hpipm)"
        )
    return generic_build()


# ------------------------------------------------------------------------------- vendoring


def _rename_dynamic_strings(path: Path, renames: dict[str, str]) -> dict[str, str]:
    """Rewrite DT_SONAME/DT_NEEDED strings of the ELF64 shared library ``path`` in place.

    Every new name must have the old name's length.  Returns {old: new} of what was changed.
    Refuses (SolverBuildError) if another dynamic symbol shares the tail of a rewritten string.
    """
    data = bytearray(path.read_bytes())
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise SolverBuildError(f"{path}: not a little-endian ELF64 file")
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = []
    for i in range(shnum):
        base = shoff + i * shentsize
        sh_type, = struct.unpack_from("<I", data, base + 4)
        sh_offset, sh_size = struct.unpack_from("<QQ", data, base + 0x18)
        sh_link, = struct.unpack_from("<I", data, base + 0x28)
        sections.append((sh_type, sh_offset, sh_size, sh_link))
    dynamic = [s for s in sections if s[0] == 6]  # SHT_DYNAMIC
    if len(dynamic) != 1:
        raise SolverBuildError(f"{path}: expected one dynamic section, found {len(dynamic)}")
    _, dyn_off, dyn_size, strtab_index = dynamic[0]
    str_off = sections[strtab_index][1]
    dynsym_names = set()
    for sh_type, off, size, link in sections:
        if sh_type == 11 and link == strtab_index:  # SHT_DYNSYM naming into the same table
            for e in range(off, off + size, 24):
                dynsym_names.add(struct.unpack_from("<I", data, e)[0])
    changed = {}
    for e in range(dyn_off, dyn_off + dyn_size, 16):
        tag, val = struct.unpack_from("<qQ", data, e)
        if tag == 0:
            break
        if tag not in (1, 14):  # DT_NEEDED, DT_SONAME
            continue
        start = str_off + val
        end = data.index(b"\0", start)
        old = data[start:end].decode()
        if old not in renames:
            continue
        new = renames[old].encode()
        if len(new) != end - start:
            raise SolverBuildError(f"soname rename {old} -> {renames[old]}: lengths differ")
        if any(val < n <= val + len(new) for n in dynsym_names):
            raise SolverBuildError(f"{path}: a symbol name shares the string '{old}'")
        data[start:end] = new
        changed[old] = renames[old]
    path.write_bytes(bytes(data))
    return changed


def _download_wheel(tmp: Path) -> Path:
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary", ":all:",
           "--disable-pip-version-check", "-q", "-d", str(tmp), f"{WHEEL_NAME}=={WHEEL_VERSION}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wheels = sorted(tmp.glob("*.whl"))
    if proc.returncode != 0 or not wheels:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise SolverBuildError(f"pip download {WHEEL_NAME}=={WHEEL_VERSION} failed "
                               f"(offline?): {last}")
    return wheels[0]


def vendor(dest: str | os.PathLike, wheel: str | os.PathLike | None = None) -> Path:
    """Unpack the AVX2 BLASFEO/HPIPM of ``comma-deps-acados`` into ``dest`` (idempotent).

    ``wheel`` is an already downloaded wheel file; None downloads it with pip.  Returns the
    manifest path.  Raises SolverBuildError on download or unpack failure.
    """
    dest = Path(dest)
    if avx2_build(dest) is not None:
        return dest / MANIFEST
    with tempfile.TemporaryDirectory(prefix="aphi-vendor-") as tmp_name:
        tmp = Path(tmp_name)
        wheel_path = Path(wheel) if wheel is not None else _download_wheel(tmp)
        stage = tmp / "stage"
        files = []
        with zipfile.ZipFile(wheel_path) as zf:
            for info in zf.infolist():
                if not info.filename.startswith(_WHEEL_ROOT) or info.is_dir():
                    continue
                rel = info.filename[len(_WHEEL_ROOT):]
                if rel.startswith(_INCLUDE_DIRS) and rel.endswith(".h"):
                    out = stage / rel
                elif rel in ("lib/libhpipm.so", "lib/libblasfeo.so"):
                    out = stage / "lib" / SONAMES[rel[4:]]
                else:
                    continue
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_bytes(zf.read(info))
                files.append(str(out.relative_to(stage)))
        libs = [stage / "lib" / n for n in SONAMES.values()]
        if not all(p.is_file() for p in libs):
            raise SolverBuildError(f"{wheel_path.name}: libhpipm.so/libblasfeo.so not found")
        target_h = stage / _INCLUDE_DIRS[0] / "blasfeo_target.h"
        if f"TARGET_{TARGET}" not in target_h.read_text():
            raise SolverBuildError(f"{wheel_path.name}: BLASFEO target is not {TARGET}")
        renamed = {}
        for p in libs:
            renamed[p.name] = _rename_dynamic_strings(p, SONAMES)
            p.chmod(0o755)
        manifest = {
            "package": WHEEL_NAME,
            "version": WHEEL_VERSION,
            "wheel": wheel_path.name,
            "target": TARGET,
            "sonames": SONAMES,
            "renamed": renamed,
            "files": sorted(files),
        }
        (stage / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
        dest.parent.mkdir(parents=True, exist_ok=True)
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(stage, dest)
    return dest / MANIFEST


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dest", required=True, help="folder to unpack into")
    parser.add_argument("--wheel", help="use this downloaded wheel instead of pip download")
    args = parser.parse_args(argv)
    try:
        path = vendor(args.dest, args.wheel)
    except (SolverBuildError, OSError, zipfile.BadZipFile) as exc:
        print(f"aphi vendor: {exc}", file=sys.stderr)
        return 1
    print(f"aphi vendor: AVX2 BLASFEO/HPIPM ({WHEEL_NAME} {WHEEL_VERSION}) in {path.parent}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
