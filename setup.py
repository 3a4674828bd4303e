"""Package list for setuptools (the metadata is in pyproject.toml).

The experiment configs live in the repository's top-level `configs/` folder, where a user of the source
tree looks for them; they are also installed as the package `jaxdc.configs` (`jaxdc/configs/*.py` in
site-packages), so that `jaxdc.config.resolve_config_path` finds them after a regular `pip install .`,
from any folder. pyproject.toml alone cannot map a folder outside `jaxdc/` into the package while also
discovering the subpackages, hence this file. The shipped model file (`jaxdc/pretrained/*.npz`) is
package data.
"""

from setuptools import find_packages, setup

setup(packages=find_packages(include=["jaxdc", "jaxdc.*"]) + ["jaxdc.configs"],
      package_dir={"jaxdc.configs": "configs"},
      package_data={"jaxdc.pretrained": ["*.npz"]})
