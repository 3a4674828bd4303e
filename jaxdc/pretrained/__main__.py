"""`python -m jaxdc.pretrained [NAME]`: prints the path of a shipped model file (default: the default one), e.g.
for `jaxdc train --init "$(python -m jaxdc.pretrained)"` or `--checkpoint "$(python -m jaxdc.pretrained rooms)"`."""

import sys

from jaxdc.pretrained import DEFAULT_SHIPPED, shipped_model_path

try:
    print(shipped_model_path(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_SHIPPED))
except ValueError as error:
    sys.exit(f"python -m jaxdc.pretrained: {error}")
