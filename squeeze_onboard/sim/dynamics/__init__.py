"""The physics kernels of ``Simulation``, one module per part of the model (docs/SIMULATOR.md):

``motors`` (thrust lag, thrust and yaw moments), ``geometry`` (attitude, the folding arms, J(beta)),
``rigid_body`` (rates from momenta, the coupled body-and-arms equations, the integrator), ``hinges``
(springs, friction, stops), ``contacts`` (detection against obstacles), ``ground`` (the floor),
``contact_force`` (penalty and friction), ``drag``; ``step`` puts them together. Compiled by numba when
it is installed (``jit``); plain Python otherwise.
"""
