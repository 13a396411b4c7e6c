"""Not code: makes pipelines/ installable with the package as `gliderlog._pipelines` (see gliderlog/resources.py)."""
