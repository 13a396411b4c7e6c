"""`gliderlog watch`: the scheduled job that brings a folder of arriving logs into the outputs.

`lock.py` keeps two passes off one output folder, `ledger.py` remembers every input file and every
deployment that needs re-deriving, `job.py` is one pass (`inbox_to_outputs`), `loop.py` runs passes
once or forever.
"""
