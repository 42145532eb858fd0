"""The demo launcher (squeeze-sim + the app as two processes) and the flight and world plots.

It sits above the flight app (runtime/) and the simulator (sim/, mockpx4/): the only part of the
package that imports both, so that the app imports neither (tests/core/test_dependencies.py).
"""
