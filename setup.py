"""Build step: ship the repository's models/ and workpieces/ inside the wheel as vpdrake/_data/.

The repository keeps them at its top level (where they are authored and reviewed); an installed
vpdrake reads them as package data (vpdrake.util.folders). Everything else is in pyproject.toml.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

DATA_FOLDERS = ("models", "workpieces")


class BuildPyWithData(build_py):
    """build_py that also copies DATA_FOLDERS into the build tree's vpdrake/_data/."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads the checkout's folders directly
        root = Path(__file__).resolve().parent
        for name in DATA_FOLDERS:
            self.copy_tree(str(root / name), str(Path(self.build_lib) / "vpdrake" / "_data" / name))


setup(cmdclass={"build_py": BuildPyWithData})
