"""The Debian packages some tests need, and the skips where one is missing.

Everything else the suite needs comes from PyPI through the README's commands (the C compiler
too: without cc/gcc/clang, fmu_build.native_shim.find_c_compiler gives the ziglang package's). A test that
needs one of these skips with a message naming the package; README.md lists them in one line
and .ci/run installs them, so that CI runs every test (tests/test_docs.py checks both lists).
`.ci/run` also runs the suite once more with libtbb12 and chromium hidden
(`.ci/without-packages`), which proves these skips.
"""
import ctypes
import shutil

import pytest

DEBIAN_PACKAGES = {
    "libtbb12": "the Ecos host shipped in ecospy (its library and CLI load libtbb.so.12)",
    "chromium": "the browser test of report.html",
}


def _skip(package: str, why: str):
    assert package in DEBIAN_PACKAGES, package
    pytest.skip(f"needs the Debian package {package} (apt-get install {package}): {why}")


def require_library(soname: str, package: str) -> None:
    """Skip unless the dynamic loader finds `soname` (e.g. libtbb.so.12)."""
    try:
        ctypes.CDLL(soname)
    except OSError as error:
        _skip(package, str(error))


def require_program(name: str, package: str) -> str:
    """The path of the program `name` (or an absolute path); skips if it is not there."""
    found = shutil.which(name)
    if found is None:
        _skip(package, f"{name} not found")
    return found
