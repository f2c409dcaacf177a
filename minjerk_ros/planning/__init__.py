"""
The planning core, numpy only.

The curve (evaluation, exact peaks, cost), the fixed-time solve, the
passage-time search, the chapter's tau1 polynomial, limits and the stop,
the nanosecond time grid; ``plan()`` in ``planning.trajectory``, imported
as ``minjerk_ros.planning.trajectory``.
"""
