"""Package list for setuptools (everything else is in pyproject.toml).

The two data packages map the repository's top-level models/ and scenarios/ into the wheel
(see pyproject.toml); they have no __init__.py, so they are named here.
"""

from setuptools import find_namespace_packages, setup

setup(packages=find_namespace_packages(include=["fwa_mj", "fwa_mj.*"],
                                       exclude=["*.__pycache__"])
      + ["fwa_mj._data.models", "fwa_mj._data.scenarios"])
