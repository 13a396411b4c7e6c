"""Only the package list, which pyproject.toml cannot say: every gliderlog package found, plus the
top-level pipelines/ and schemas/ mapped in as data packages (see [tool.setuptools.package-dir])."""

from setuptools import find_packages, setup

setup(packages=find_packages(include=["gliderlog", "gliderlog.*"])
      + ["gliderlog._pipelines", "gliderlog._pipelines.mappings", "gliderlog._schemas"])
