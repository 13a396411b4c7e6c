"""The exit statuses of every command, in one place (README, "Commands")."""

OK = 0
REJECTED = 1  # some input was rejected with a reason; the rest was processed
USAGE = 2  # bad arguments or pipeline file
LOCK_BUSY = 3  # watch: another pass holds DIR/.gliderlog/lock (and --wait was not given)
NO_VIEWER = 4  # view: no display or viewer here; --save works without one
INTERNAL_ERROR = 5  # a bug of ours (traceback in the report); the rest was processed. Monitor for it.


class UsageError(Exception):
    """What the command was told cannot be used (an argument, the pipeline file, the executor, the
    output folder): the message names it; exit USAGE."""
