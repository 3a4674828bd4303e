"""`python -m jaxdc.pretrained`: prints the shipped model file's path, e.g. for `jaxdc train --init "$(...)"`."""

from jaxdc.pretrained import SHIPPED_MODEL

print(SHIPPED_MODEL)
