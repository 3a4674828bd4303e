"""Fixtures of the workflow tests: this source tree built as a wheel and installed (not editable) in a
temporary folder, so that the workflows are run the way a user of `pip install .` runs them."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

REPOSITORY = pathlib.Path(__file__).resolve().parents[2]
# What a wheel is built from: the metadata, the package and the configs it ships.
SOURCES = ("pyproject.toml", "setup.py", "README.md", "jaxdc", "configs")


@dataclasses.dataclass(frozen=True)
class InstalledJaxdc:
    """A non-editable install of jaxdc in `site` (its dependencies are the running interpreter's)."""

    site: pathlib.Path

    def environment(self) -> dict[str, str]:
        # Only the install on the path: neither the source tree nor an editable install may be imported.
        return dict(os.environ, PYTHONPATH=str(self.site))

    def run(self, *args: str, cwd: pathlib.Path, timeout: float = 900) -> subprocess.CompletedProcess:
        """`jaxdc ARGS...` (the installed console script) run in `cwd`."""
        return subprocess.run([sys.executable, str(self.site / "bin" / "jaxdc"), *args], cwd=cwd,
                              env=self.environment(), capture_output=True, text=True, timeout=timeout)

    def python(self, code: str, cwd: pathlib.Path) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=self.environment(),
                              capture_output=True, text=True, timeout=120)


def build_and_install(workdir: pathlib.Path, sources: tuple[str, ...] = SOURCES) -> InstalledJaxdc:
    """Copies `sources` of the repository to `workdir/src`, builds the wheel there (offline, with this
    environment's setuptools) and installs it without dependencies into `workdir/site`."""
    source = workdir / "src"
    source.mkdir()
    for name in sources:
        if (REPOSITORY / name).is_dir():
            shutil.copytree(REPOSITORY / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(REPOSITORY / name, source / name)
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    subprocess.run(pip + ["wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", str(workdir / "wheel"),
                          str(source)], check=True, capture_output=True, timeout=300)
    (wheel,) = (workdir / "wheel").glob("jaxdc-*.whl")
    subprocess.run(pip + ["install", "--no-deps", "--no-index", "--target", str(workdir / "site"), str(wheel)],
                   check=True, capture_output=True, timeout=300)
    return InstalledJaxdc(workdir / "site")


@pytest.fixture(scope="session")
def installed_jaxdc(tmp_path_factory) -> InstalledJaxdc:
    return build_and_install(tmp_path_factory.mktemp("install"))
