"""Benchmarks of the propagation (and the train step): what `jaxdc bench` and the scripts in benchmarks/ run.

measure     machine info, timers, the resident-memory sampler, the matmul peak and the memory bandwidth
programs    the benchmarked propagation programs (JAX and torch, factored and per-edge), inputs, FLOP counts
roofline    the bytes a propagation step must move (a model from the shapes)
graphcspn   GraphCSPN's propagation module from a user's checkout, as an external anchor
worker      one case measured in its own process, and the protocol to its caller; rounds pooled
breakdown   one step's time split into neighbour search, gathers and the rest
train_step  the whole network's jitted train step, images/s
report      Markdown and JSON writers; ratios that name what they compare
command     the `jaxdc bench` command
"""
