"""The experiment configs, one per file, each with `get_config() -> jaxdc.config.Config`.

Installed as `jaxdc.configs` (see setup.py); `jaxdc --config NAME` finds them by name. They are loaded
from their file (`jaxdc.config.load_config`), never imported as modules.
"""
