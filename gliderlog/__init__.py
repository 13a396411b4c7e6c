"""gliderlog: Slocum glider logs to Parquet, reconstructed tracks and currents, MCAP replay."""

__version__ = "0.1.0"
