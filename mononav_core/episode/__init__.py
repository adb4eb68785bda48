"""The parts of one episode, each with explicit inputs (the :class:`~mononav_core.loop.Run` composes them).

- :mod:`.records`: what the step cycle records and how an episode ends (``StepRecord``, ``EpisodeEnd``);
- :mod:`.timer`: the stage timer (mean and median milliseconds per stage);
- :mod:`.recovery`: the recovery policy after a planner or monitor stop (blocked spells, the path rule);
- :mod:`.navigation`: the live step cycle (plan, recover, fly, hover after a monitor stop);
- :mod:`.setpoints`: the path of every setpoint: validation, then the collision monitor;
- :mod:`.ending`: how an exception becomes an outcome, and the landing that cannot be skipped;
- :mod:`.summary_builder`: the typed :class:`~mononav_core.summary.RunSummary` from the run's figures;
- :mod:`.provenance`: version, commit, date, command line and config hash of the run;
- :mod:`.settings`: the ``run.ending`` and ``run.estimate_watch`` settings.

A playback run (:mod:`mononav_core.playback`) composes the same parts with its own step cycle.
"""
