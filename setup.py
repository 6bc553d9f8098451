"""Packages of vrs-symbolic (the metadata is in pyproject.toml).

``gains/`` stays at the top of the checkout (the design card's layout) and ships inside the
package as ``vrs_symbolic.gains``, so a non-editable install loads the gain sets by name;
pyproject.toml cannot both find the packages and map one of them to another folder.
"""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["vrs_symbolic", "vrs_symbolic.*"]) + ["vrs_symbolic.gains"],
    package_dir={"vrs_symbolic.gains": "gains"},
)
