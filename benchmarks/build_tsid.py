"""Build TSID from its source distribution, with its Python bindings, against this environment's
pinocchio, and install it here: the reference of ``bench_reference.py --reference tsid``.

Why from source: tsid 1.10.0's wheels (the bindings) crash in ``RobotWrapper``'s constructor with
pinocchio 4.0.0 and 4.1.0 (MemoryError, then heap corruption), and libtsid 1.10.0 (the C++
library they need) has wheels for CPython 3.14 only, so pip builds it from source anyway.
Built together against the installed pinocchio and eigenpy, the two work (tried with pinocchio
4.1.0, eigenpy 3.13.0, cmeel-boost 1.90.0, on 2026-12-15: about 3 minutes on 2 cores).

Steps:

1. install the build requirements at the versions installed here (``libpinocchio[build]``,
   ``pin[build]``, ``eigenpy[build]``, ``cmeel[build]``, ``eiquadprog[build]``);
2. download libtsid's source distribution from PyPI's simple index (``--version``, default
   1.10.0), checked against the index's sha256 (``pip download`` would prepare its metadata,
   which with cmeel builds the whole library once more: 2.5 minutes here);
3. switch its Python bindings on (that package builds them off) and name the build
   ``tsid-local``, so that pip does not mistake it for PyPI's tsid;
4. build a wheel without build isolation, so that it compiles against what is installed;
5. remove PyPI's tsid and libtsid if present (their files collide), install the wheel;
6. check, in a fresh interpreter, that TSID builds a RobotWrapper of Talos.

The work happens in a temporary directory; nothing is installed unless the wheel built. Run it
in the environment that runs the benchmark::

    python benchmarks/build_tsid.py [--version 1.10.0] [--keep-wheel DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.metadata
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import urllib.request
from pathlib import Path

SIMPLE_INDEX = "https://pypi.org/simple/libtsid/"

SMOKE = """
import pinocchio as pin, tsid, wbc
robot = wbc.load_robot("talos")
rw = tsid.RobotWrapper(robot.model, False)
assert rw.nv == robot.nv and rw.na == robot.na, (rw.nv, rw.na)
print(f"TSID works: RobotWrapper of Talos, nv = {rw.nv}, pinocchio {pin.__version__}")
"""


class BuildError(RuntimeError):
    """A step of the build failed; the message says which and what to do."""


def _installed(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        raise BuildError(f"{dist} is not installed here; install the project first: pip install -e .") from None


def _run(step: str, cmd: list[str], **kw) -> subprocess.CompletedProcess:
    print(f"build_tsid: {step}", flush=True)
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if res.returncode != 0:
        tail = "\n".join((res.stdout + res.stderr).splitlines()[-30:])
        raise BuildError(f"{step} failed (exit {res.returncode}):\n{tail}")
    return res


def _pip(*args: str) -> list[str]:
    return [sys.executable, "-m", "pip", *args]


def patch_pyproject(text: str) -> str:
    """libtsid's pyproject with the Python bindings on, tests off, the bindings' build
    requirements added, and the distribution named ``tsid-local``."""
    if '"-DBUILD_PYTHON_INTERFACE=OFF"' not in text or 'name = "libtsid"' not in text:
        raise BuildError("libtsid's pyproject.toml is not laid out as this script expects (bindings switch, name)")
    text = text.replace('"-DBUILD_PYTHON_INTERFACE=OFF"', '"-DBUILD_PYTHON_INTERFACE=ON", "-DBUILD_TESTING=OFF"')
    text = text.replace('name = "libtsid"', 'name = "tsid-local"')
    text, n = re.subn(r'(requires = \[\n(?:  "[^"]*",?\n)*?)(  "libpinocchio\[build\]")\n\]',
                      r'\1\2,\n  "eigenpy[build]",\n  "pin[build]"\n]', text, count=1)
    if n != 1:
        raise BuildError("libtsid's pyproject.toml is not laid out as this script expects (build requirements)")
    return text


def download_sdist(version: str, dest: Path) -> Path:
    """libtsid ``version``'s source distribution from PyPI, its sha256 checked against the index's."""
    print(f"build_tsid: downloading libtsid {version}'s source distribution", flush=True)
    try:
        with urllib.request.urlopen(SIMPLE_INDEX, timeout=60) as r:
            page = r.read().decode()
        m = re.search(r'href="([^"#]*/libtsid-' + re.escape(version) + r'\.tar\.gz)#sha256=([0-9a-f]{64})"', page)
        if m is None:
            raise BuildError(f"PyPI lists no source distribution of libtsid {version} ({SIMPLE_INDEX})")
        with urllib.request.urlopen(m.group(1), timeout=600) as r:
            data = r.read()
    except OSError as exc:
        raise BuildError(f"downloading from PyPI failed: {exc}") from exc
    if hashlib.sha256(data).hexdigest() != m.group(2):
        raise BuildError(f"the downloaded libtsid-{version}.tar.gz does not match the sha256 PyPI gives")
    path = dest / f"libtsid-{version}.tar.gz"
    path.write_bytes(data)
    return path


def build(version: str, keep_wheel: Path | None) -> None:
    pins = {d: _installed(d) for d in ("pin", "libpinocchio", "eigenpy", "cmeel-boost")}
    if not pins["cmeel-boost"].startswith("1.90"):
        raise BuildError(f"libtsid {version} requires cmeel-boost ~= 1.90, and this environment has "
                         f"{pins['cmeel-boost']} (pinocchio {pins['pin']}); use pinocchio 4.1.0, which uses 1.90")
    _run("installing the build requirements at the installed versions",
         _pip("install", "-q", "cmeel[build]", "eiquadprog[build]", f"libpinocchio[build]=={pins['libpinocchio']}",
              f"pin[build]=={pins['pin']}", f"eigenpy[build]=={pins['eigenpy']}",
              f"cmeel-boost=={pins['cmeel-boost']}"))
    with tempfile.TemporaryDirectory(prefix="wbc-tsid-") as tmp:
        tmp = Path(tmp)
        sdist = download_sdist(version, tmp)
        with tarfile.open(sdist) as tar:
            tar.extractall(tmp, filter="data")
        src = tmp / f"libtsid-{version}"
        pyproject = src / "pyproject.toml"
        pyproject.write_text(patch_pyproject(pyproject.read_text()))
        wheels = tmp / "wheels"
        _run("building the wheel (C++ library and Python bindings; minutes)",
             _pip("wheel", "--no-build-isolation", "--no-deps", "-w", str(wheels), str(src)))
        built = list(wheels.glob("tsid_local-*.whl"))
        if len(built) != 1:
            raise BuildError(f"expected one built wheel, found {[p.name for p in built]}")
        if keep_wheel is not None:
            keep_wheel.mkdir(parents=True, exist_ok=True)
            shutil.copy2(built[0], keep_wheel)
        _run("removing PyPI's tsid and libtsid", _pip("uninstall", "-y", "-q", "tsid", "libtsid"))
        _run("installing the built wheel", _pip("install", "-q", "--no-deps", "--force-reinstall", str(built[0])))
    try:
        res = _run("checking TSID in a fresh interpreter", [sys.executable, "-c", SMOKE])
    except BuildError:
        subprocess.run(_pip("uninstall", "-y", "-q", "tsid-local"), check=False)
        raise
    print(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--version", default="1.10.0", help="libtsid's version on PyPI (default 1.10.0)")
    ap.add_argument("--keep-wheel", type=Path, default=None, help="also copy the built wheel to this folder")
    args = ap.parse_args()
    try:
        build(args.version, args.keep_wheel)
    except BuildError as exc:
        print(f"build_tsid: {exc}", file=sys.stderr)
        raise SystemExit(1) from None


if __name__ == "__main__":
    main()
