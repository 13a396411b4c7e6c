"""The one small interface every executor implements."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol


class Executor(Protocol):
    name: str
    workers: int  # processes that run units at once

    def map_unordered(self, fn: Callable[..., Any], tasks: Iterable[tuple],
                      on_crash: Callable[[tuple, str], Any] | None = None) -> Iterator[Any]:
        """fn(*task) for every task, yielded as each finishes (the caller keys results itself);
        on_crash(task, why) stands for the result of a task whose process keeps dying on it."""
        ...

    def close(self) -> None: ...

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc) -> None: ...
