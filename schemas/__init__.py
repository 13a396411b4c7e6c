"""Not code: makes schemas/ installable with the package as `gliderlog._schemas` (see gliderlog/resources.py)."""
