"""The one exception of the planning core."""


class PlanningError(ValueError):
    """A movement request that cannot be planned; the message names why."""
