"""Where units of work run: this machine's processes (`local`) or a Dask cluster (`dask`).

A stage hands an executor a function and its argument tuples (one input file for ingest, one
deployment for navigation, replay and export) and takes the results back, in any order; it never
knows which executor runs it. Workers write their outputs themselves (write-then-rename into a
folder every worker sees); only the calling process writes reports and the watch ledger.
"""

from gliderlog.executors.base import Executor
from gliderlog.executors.registry import EXECUTORS, make_executor

__all__ = ["EXECUTORS", "Executor", "make_executor"]
