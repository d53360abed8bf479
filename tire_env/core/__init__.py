"""The compiled core: the simulation's per-wheel algorithms, each written once as plain
scalar code and compiled with numba (:mod:`tire_env.core._jit`).

* :mod:`tire_env.core.tire` — the brush tire (geometry, stiffness, transient force);
* :mod:`tire_env.core.wheel` — one physics step of a wheel and its actuators, for one
  wheel (:func:`~tire_env.core.wheel.advance`) or N (:func:`~tire_env.core.wheel.advance_batch`);
* :mod:`tire_env.core.encoder` — the wheel encoder's M/T speed, for one wheel or N;
* :mod:`tire_env.core.layout` — the constants vectors and the state's field positions.

The kernels hold no state and draw no random numbers: the envs' numpy generators draw the
noise outside them, so a seed gives the same episode compiled or not. The numpy
implementation they replaced is kept as the oracle in ``tests/reference.py``; see
docs/architecture.md ("The compiled core").
"""
