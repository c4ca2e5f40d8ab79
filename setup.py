"""Finds the packages (pyproject.toml holds everything else): every package under ``monopick/``, and the top-level
``kernels/`` and ``scenes/`` folders shipped as ``monopick.kernels`` and ``monopick.scenes``."""

from setuptools import find_packages, setup

TOP_LEVEL = {"monopick.kernels": "kernels", "monopick.scenes": "scenes"}

setup(
    packages=find_packages(include=["monopick", "monopick.*"]) + list(TOP_LEVEL),
    package_dir=TOP_LEVEL,
)
