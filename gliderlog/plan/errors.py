"""The planning commands' one error: what a plan cannot be made from (exit status 2)."""


class PlanError(ValueError):
    """Arguments or inputs a plan cannot be made from (said to the user, exit status 2)."""
