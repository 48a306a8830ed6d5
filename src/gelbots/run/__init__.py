"""The one run path of the package: every command and API entry drives these programs.

* :mod:`gelbots.run.loop`: the run program (protocol -> phases -> observation intervals ->
  compiled chunks), the rest criterion, one :class:`~gelbots.run.loop.StepRecord` per step;
  :func:`~gelbots.run.loop.advance_to` and :func:`~gelbots.run.loop.advance_to_rest` for a
  single world;
* :mod:`gelbots.run.sinks`: what a run writes after every observation (series frames, exact
  checkpoints, the run log) and the state <-> arrays conversion of checkpoints;
* :mod:`gelbots.run.directory`: a run in a run directory, and its resume;
* :mod:`gelbots.run.progress`: the periodic progress lines of a run (logger
  ``gelbots.progress``, INFO);
* :mod:`gelbots.run.signals`: SIGINT/SIGTERM as a clean stop with a checkpoint;
* :mod:`gelbots.run.lockstep`: many programs at once, their chunks batched (docs/batching.md).
"""
