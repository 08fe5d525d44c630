"""The real-time runtime: the assist-as-needed controller on RMD-X8 motors over CAN, with a
safety supervisor, simulated motors and MCAP session logs (``docs/runtime.md``).

- :mod:`aanexo.runtime.rig`: rig files (the bench's buses, motors, safety settings);
- :mod:`aanexo.runtime.session`: :func:`prepare` and :class:`Session` (the loop);
- :mod:`aanexo.runtime.bus`: python-can buses and the simulated-motor server;
- :mod:`aanexo.runtime.log`: the MCAP session log and :func:`read_log`;
- :mod:`aanexo.runtime.stability`: the sampled loop's stability at the runtime's rate;
- :mod:`aanexo.runtime.emg_source`: where the runtime's sEMG comes from.

The numeric core of every tick is Rust (:class:`aanexo._core.Runtime`).
"""
