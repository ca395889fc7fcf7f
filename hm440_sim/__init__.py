"""hm440 plant library: the GM Hydramatic 440 powertrain, importable without ROS.

The numba cache's folder (named after the compiled sources' hash) is set up where numba
is, in :mod:`hm440_sim.jit`.
"""
