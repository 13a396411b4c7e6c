"""The in-memory shape of one Slocum log file, shared by the simulator and its writers.

A `SensorTable` is what one `.dbd`/`.ebd` (or its DBA/CSV rendering) holds: the sensor list
in file order and one value per record per sensor. Every column is float64 whatever the
sensor's byte size; NaN means "not updated in this record". Integer sensors (size 1 or 2)
hold whole numbers in range for int8/int16.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DTYPE_OF_SIZE = {1: np.dtype("int8"), 2: np.dtype("int16"), 4: np.dtype("float32"), 8: np.dtype("float64")}


@dataclass(frozen=True)
class Sensor:
    name: str
    units: str
    size: int  # bytes on disk: 1 int8, 2 int16, 4 float32, 8 float64

    @property
    def dtype(self) -> np.dtype:
        return DTYPE_OF_SIZE[self.size]


@dataclass
class SensorTable:
    """One log file's records.

    header: the ASCII header fields a writer needs beyond the sensor list, at least
    `the8x3_filename`, `full_filename` (glider-YYYY-DDD-M-S), `filename_extension`
    (dbd/ebd/...), `mission_name`, `fileopen_time` (`Thu_Jul_24_17:03:02_2014` style).
    """

    sensors: list[Sensor]
    columns: dict[str, np.ndarray]
    header: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = {len(self.columns[s.name]) for s in self.sensors}
        if len(n) > 1:
            raise ValueError(f"columns of unequal length: {sorted(n)}")

    @property
    def n_records(self) -> int:
        return len(self.columns[self.sensors[0].name]) if self.sensors else 0
