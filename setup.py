"""Build of wbc's compiled kernel ``wbc._kernel``; the project's metadata is in pyproject.toml.

The kernel is C++ that calls Pinocchio on the ``Model``/``Data`` objects of Pinocchio's Python
bindings, so it compiles against the headers and links the libraries of the very ``pin`` wheel that
runs it (pinned to one version in pyproject.toml, build and runtime alike): Pinocchio, Boost.Python
and Boost from ``cmeel.prefix`` of the build environment, Eigen from ``cmeel-eigen``. The extension
carries an rpath to ``../cmeel.prefix/lib`` (the wheel's neighbour in site-packages); wbc/kernel.py
imports ``pinocchio`` first, which loads the same libraries, so an in-place (editable) build works too.

This file also copies ``robots/`` and ``tasks/`` into the wheel as ``wbc/_data/{robots,tasks}``
(an editable install reads them from the source tree instead, see wbc/profiles.py).
"""

from __future__ import annotations

import shutil
import sys
import sysconfig
import tempfile
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py
from setuptools.errors import CompileError, SetupError

ROOT = Path(__file__).resolve().parent
SOURCES = ["wbc/csrc/module.cpp", "wbc/csrc/plan_fill.cpp", "wbc/csrc/certificate.cpp", "wbc/csrc/hierarchy.cpp"]
HEADERS = ["wbc/csrc/views.hpp", "wbc/csrc/pinobj.hpp", "wbc/csrc/plan_fill.hpp", "wbc/csrc/certificate.hpp", "wbc/csrc/hierarchy.hpp"]
# The compile definitions of Pinocchio's exported CMake target (lib/cmake/pinocchio/pinocchioTargets.cmake):
# boost::variant of 20+ joint types needs the larger MPL limits; the library's explicit template
# instantiations are used instead of recompiling the algorithms.
DEFINES = [
    ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
    ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
    ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
    ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
    ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None),
    ("NDEBUG", None),
]


def _find(relative: str) -> Path | None:
    """The first ``<site dir>/cmeel.prefix`` on sys.path that contains ``relative``."""
    for entry in sys.path:
        prefix = Path(entry or ".") / "cmeel.prefix"
        if (prefix / relative).exists():
            return prefix
    return None


def _locate() -> dict[str, Path]:
    """Include and library folders of the kernel's dependencies; SetupError naming what is missing."""
    py_include = Path(sysconfig.get_paths()["include"])
    pyver = f"{sys.version_info.major}{sys.version_info.minor}"
    wants = {
        "pinocchio headers (pip package 'pin')": "include/pinocchio/config.hpp",
        "Boost.Python headers (pip package 'cmeel-boost', a dependency of 'pin')": "include/boost/python.hpp",
        "Eigen headers (pip package 'cmeel-eigen')": "include/eigen3/Eigen/Core",
        "the Pinocchio library (pip package 'libpinocchio')": "lib/libpinocchio_default.so",
        f"the Boost.Python library for Python {pyver} (pip package 'cmeel-boost')": f"lib/libboost_python{pyver}.so",
    }
    found, missing = {}, []
    for what, rel in wants.items():
        prefix = _find(rel)
        if prefix is None:
            missing.append(f"{what}: no cmeel.prefix/{rel} on sys.path")
        found[rel] = prefix
    if not (py_include / "Python.h").exists():
        missing.append(f"Python's C headers: no Python.h in {py_include} (Debian: apt install python3-dev)")
    if missing:
        raise SetupError(
            "wbc: cannot build the compiled kernel wbc._kernel; missing:\n  - " + "\n  - ".join(missing)
            + "\n(pip install . installs the build requirements of pyproject.toml; with --no-build-isolation"
            " install them yourself)"
        )
    return {
        "pinocchio": found["include/pinocchio/config.hpp"] / "include",
        "boost": found["include/boost/python.hpp"] / "include",
        "eigen": found["include/eigen3/Eigen/Core"] / "include" / "eigen3",
        "lib_pinocchio": found["lib/libpinocchio_default.so"] / "lib",
        "lib_boost": found[f"lib/libboost_python{pyver}.so"] / "lib",
        "boost_python": Path(f"boost_python{pyver}"),
    }


class BuildKernel(build_ext):
    """build_ext that finds the cmeel prefix and checks for a working C++17 compiler first."""

    def build_extensions(self) -> None:
        paths = _locate()
        self._check_compiler()
        for ext in self.extensions:
            ext.include_dirs += [str(paths["pinocchio"]), str(paths["boost"]), str(paths["eigen"])]
            ext.library_dirs += sorted({str(paths["lib_pinocchio"]), str(paths["lib_boost"])})
            ext.libraries += ["pinocchio_default", str(paths["boost_python"])]
        super().build_extensions()

    def _check_compiler(self) -> None:
        exe = self.compiler.compiler_so[0]  # the unix compiler driver (CC, default gcc / cc)
        if shutil.which(exe) is None:
            raise SetupError(f"wbc: cannot build the compiled kernel: no C/C++ compiler {exe!r} on PATH "
                             "(Debian: apt install g++; or set CC/CXX)")
        with tempfile.TemporaryDirectory() as tmp:
            src = Path(tmp) / "probe.cpp"
            src.write_text("#include <optional>\nint probe() { std::optional<int> x = 1; return *x; }\n")
            try:
                self.compiler.compile([str(src)], output_dir=tmp, extra_postargs=["-std=c++17"])
            except CompileError as e:
                raise SetupError(
                    f"wbc: cannot build the compiled kernel: the compiler {exe!r} does not compile C++17 "
                    f"(is g++ installed? Debian: apt install g++): {e}"
                ) from None


class BuildPyWithData(build_py):
    """build_py that puts robots/ and tasks/ into the wheel as wbc/_data/{robots,tasks}."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return  # an editable install reads robots/ and tasks/ from the source tree
        for kind in ("robots", "tasks"):
            target = Path(self.build_lib) / "wbc" / "_data" / kind
            if target.exists():
                shutil.rmtree(target)
            shutil.copytree(ROOT / kind, target, ignore=shutil.ignore_patterns("*~", ".*"))


kernel = Extension(
    "wbc._kernel",
    sources=SOURCES,
    depends=HEADERS,
    language="c++",
    define_macros=DEFINES,
    extra_compile_args=["-std=c++17", "-O2", "-g0", "-fvisibility=hidden", "-Wno-deprecated-declarations",
                        "-ffp-contract=off"],
    extra_link_args=["-Wl,-rpath,$ORIGIN/../cmeel.prefix/lib"],
)

setup(ext_modules=[kernel], cmdclass={"build_ext": BuildKernel, "build_py": BuildPyWithData})
