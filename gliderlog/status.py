"""The exit statuses of every command, in one place (README, "Commands")."""

OK = 0
REJECTED = 1  # some input was rejected with a reason; the rest was processed
USAGE = 2  # bad arguments or pipeline file
LOCK_BUSY = 3  # watch: another pass holds DIR/.gliderlog/lock (and --wait was not given)
NO_VIEWER = 4  # view: no display or viewer here; --save works without one
INTERNAL_ERROR = 5  # a bug of ours (traceback in the report); the rest was processed. Monitor for it.
EXECUTOR_LOST = 6  # the Dask scheduler went away mid-run: what finished is in place, the rest is not; run again


class UsageError(Exception):
    """What the command was told cannot be used (an argument, the pipeline file, the executor, the
    output folder): the message names it; exit USAGE."""


class ExecutorLost(Exception):
    """The cluster running the units went away mid-run (the scheduler stopped, the network
    dropped): the message says where and how far the run got; exit EXECUTOR_LOST."""
