"""The benchmarks behind ``hphjax bench``: each suite a function returning a JSON-able dict.

* `hphjax_bench.throughput.rollout_throughput` (suite ``rollout``): the forward MJX rollout
  (BEMT every step) vs batch: steps/s and simulated vehicle-seconds per wall second;
  compile time apart from run time.
* `hphjax_bench.peers.peers` (suite ``peers``): the MJX rollout against the plain-MuJoCo-C
  peers (a Python loop with a numpy BEMT; B ``MjData`` in lockstep with one vectorised
  numpy call per step; with numba installed, the same lockstep compiled by numba, parallel
  over vehicles and elements; ``mujoco.rollout`` without aero as the ceiling of C
  stepping), side by side in one run, same vehicle, same loads; the C peer's trajectory is
  checked against the MJX rollout, and the host's load average is recorded before and
  after (the peers share it).
* `hphjax_bench.map_stages.map_stages` (suite ``map``): a stability map with the time split
  by stage: every stage a separately jitted function timed with ``block_until_ready``
  (rollout + reduction, identification: Hankel / QR / SVD / realisation, eigenvalues, orbit
  solve, monodromy + multipliers, host transfer, store), next to the sweep's own
  `hphjax.sweep.Evaluator.evaluate`.
* `hphjax_bench.grad.grad_cost` (suite ``grad``): the vmapped spectral-radius gradient
  (`hphjax.optimize.gradients.floquet_grad_fn`) against the forward evaluation of the same
  cells: time and XLA temp memory (``compiled.memory_analysis()``).
* `hphjax_bench.throughput.scaling` (suite ``scaling``): cost vs batch, elements per blade
  (the simulator rebuilt), simulated time and devices.
* `hphjax_bench.op_profile.step_profile` (suite ``profile``): where one rollout step's time
  goes, op by op: the compiled rollout run under ``jax.profiler``, each XLA op's (fusion's)
  time per vehicle-step with the hphjax / MJX functions whose code it holds (from the
  compiled module's stack frames), and the shares by source file.

Modules: `hphjax_bench.suite` (`run_suite`: the named suites on one vehicle, one dict),
`hphjax_bench.timing` (compile and run timers, device info, the batch of designs),
`hphjax_bench.throughput`, `hphjax_bench.peers`, `hphjax_bench.map_stages`,
`hphjax_bench.grad`, `hphjax_bench.op_profile` (the suites), `hphjax_bench.plots`
(`plot_suite`: the figures), and the peers themselves: `hphjax_bench.peers_numpy` (the
numpy BEMT and loads), `hphjax_bench.peers_c` (MuJoCo C stepping: naive loop, lockstep,
``mujoco.rollout``), `hphjax_bench.peers_numba` (the numba-compiled lockstep).

This module holds only `SUITES` and imports nothing: the command's flag checks read it
before JAX starts; import the modules above for the suites.

Timings: ``compile_s`` is ``jit(...).lower(...).compile()`` (with JAX's persistent cache a
second run may read it from disk); ``run_s`` is the best of ``repeat`` calls after a
warm-up call, each ended by ``jax.block_until_ready``.
"""

from __future__ import annotations

SUITES = ("rollout", "peers", "map", "grad", "scaling", "profile")
