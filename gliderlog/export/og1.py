"""Placeholder replaced below."""
class Og1Exporter:
    name = "og1"
    required = {}
