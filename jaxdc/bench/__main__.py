"""`python -m jaxdc.bench --worker '<case json>'`: one benchmark case in this process (`jaxdc.bench.worker`)."""

import sys

from jaxdc.bench.worker import worker_main

sys.exit(worker_main(sys.argv[1:]))
