"""Builds the native SIS step (``inference/kernels/sis_step.c``) at install time, as the optional
extension ``inference._sis_step`` (a plain shared library that :mod:`inference.native` loads with
ctypes). Without a C compiler or glibc's libmvec the install still succeeds and the native form
says it was not built; everything else is in ``pyproject.toml``."""

import hashlib
from pathlib import Path

from setuptools import Extension, setup

SOURCE = Path("inference") / "kernels" / "sis_step.c"
# the source's hash goes into the library, so that a library built from another version is refused
DIGEST = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:16]

setup(
    ext_modules=[
        Extension(
            "inference._sis_step",
            sources=[str(SOURCE)],
            extra_compile_args=["-O3", "-march=native", "-fno-math-errno"],
            libraries=["mvec", "m"],
            define_macros=[("PGM_SIS_SOURCE_DIGEST", f'"{DIGEST}"')],
            optional=True,
        )
    ]
)
