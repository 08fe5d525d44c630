"""The real-time runtime: the assist-as-needed controller on RMD-X8 motors over CAN, with a
safety supervisor, simulated motors and MCAP session logs (``docs/runtime.md``).

- :mod:`aanexo.runtime.rig`, :mod:`~aanexo.runtime.subject`: rig files (the bench's buses,
  motors, safety settings) and subject files (the person's limits);
- :mod:`aanexo.runtime.prepare`: :func:`prepare` (every check done, the Rust runtime built,
  nothing sent), with :mod:`~aanexo.runtime.preflight` (what the limb will meet) and
  :mod:`~aanexo.runtime.stability` (the sampled loop's stability at the runtime's rate);
- :mod:`aanexo.runtime.session`: :class:`Session`, a session's phases on real or simulated
  motors; the jobs it calls on: :mod:`~aanexo.runtime.motors` (the motor protocol: probe,
  re-read, arm, shutdown; ``motors scan`` too), :mod:`~aanexo.runtime.tick` (one tick),
  :mod:`~aanexo.runtime.pacer`, :mod:`~aanexo.runtime.realtime` (the loop's conditions),
  :mod:`~aanexo.runtime.signals` (the operator's stops), :mod:`~aanexo.runtime.console` (the
  status stream), :mod:`~aanexo.runtime.summary`, :mod:`~aanexo.runtime.exits` (exit statuses
  and stop causes) and :mod:`~aanexo.runtime.faults` (``--fault``);
- :mod:`aanexo.runtime.lockstep`: the runtime against simulated motors, no clock, no bus;
- :mod:`aanexo.runtime.bus`: python-can buses and the simulated-motor server;
- :mod:`aanexo.runtime.log`: the MCAP session log and :func:`read_log`;
  :mod:`~aanexo.runtime.review`: a recorded session's report, export and replay;
- :mod:`aanexo.runtime.emg_source`: where the runtime's sEMG comes from;
  :mod:`~aanexo.runtime.live`: the Foxglove live view.

The numeric core of every tick is Rust (:class:`aanexo._core.Runtime`). Offline code (studies,
reports, the session review, identification) takes :func:`prepare` and :func:`lockstep` from
their own modules and never loads :mod:`~aanexo.runtime.session`.
"""
