"""Binary Slocum logs (.dbd .ebd .sbd .tbd .mbd .nbd and the LZ4 .?cd forms), decoded by xarray-dbd."""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa

from gliderlog.ingest import cache
from gliderlog.ingest.base import DecodedLog, LogIdentity, ReadContext, RejectedFile, kind_of_ext, parse_long_name
from gliderlog.ingest.cycles import data_end, undecoded_bytes
from gliderlog.ingest.columns import TIME_SENSORS, clock_flags, decoded_to_arrow, merged_time, name_flags, time_from_seconds
from gliderlog.ingest.slocum_header import (compressed, fileopen_to_unix, is_compressed, lz4_blocks, parse_ascii_header,
                                            plain_bytes)

EXTENSIONS = {prefix + suffix for prefix in "demnst" for suffix in ("bd", "cd")}
KNOWN_BYTES_LEN = 16
CRC = re.compile(r"[0-9A-Fa-f]{8}")
MAX_SENSORS = 65535  # a full-resolution log lists ~2000; a header claiming more is damage, not a glider


def header_counts(fields: dict[str, str]) -> tuple[int, int, int]:
    """(total_num_sensors, sensors_per_cycle, state_bytes_per_cycle), checked against each other:
    the decoder sizes its buffers and loops from them, so an absurd count is refused here."""
    counts = []
    for key in ("total_num_sensors", "sensors_per_cycle", "state_bytes_per_cycle"):
        text = fields.get(key)
        if text is None:
            raise RejectedFile(f"malformed header: no {key} line")
        try:
            value = int(text)
        except ValueError:
            raise RejectedFile(f"malformed header: {key} is {text[:40]!r}, not a count") from None
        if not 0 < value <= MAX_SENSORS:
            raise RejectedFile(f"implausible header: {key} is {value} (a Slocum log has 1 to {MAX_SENSORS})")
        counts.append(value)
    total, per_cycle, state_bytes = counts
    if per_cycle > total:
        raise RejectedFile(f"implausible header: sensors_per_cycle {per_cycle} exceeds total_num_sensors {total}")
    if state_bytes != (per_cycle + 3) // 4:
        raise RejectedFile(f"implausible header: state_bytes_per_cycle {state_bytes} does not fit "
                           f"sensors_per_cycle {per_cycle} (2 bits each: {(per_cycle + 3) // 4})")
    if fields.get("sensor_list_factored", "0").strip() not in ("0", "1"):
        raise RejectedFile(f"malformed header: sensor_list_factored is {fields['sensor_list_factored'][:40]!r}")
    return total, per_cycle, state_bytes


def _parsed_head(head: bytes, ext: str) -> tuple[dict[str, str], int, bytes]:
    """The header parsed from the first bytes of a log: a compressed one's LZ4 blocks taken one
    at a time until the header is whole (writers cut blocks anywhere: some of 15 bytes)."""
    if not compressed(head, ext):
        return (*parse_ascii_header(head), head)
    plain, short = b"", None
    for block in lz4_blocks(head):  # a block cut by the end of `head` raises, as a cut file's does
        plain += block
        try:
            return (*parse_ascii_header(plain), plain)
        except RejectedFile as exc:
            if not str(exc).startswith("truncated header"):
                raise
            short = exc
    if short is None:
        return (*parse_ascii_header(plain), plain)  # no block at all: says why
    raise short


class BinaryAdapter:
    name = "binary"
    libraries = ("xarray_dbd",)  # xarray and pandas with it: 0.3 s (see `base.Adapter`)

    def sniff(self, path: Path, head: bytes) -> bool:
        return path.suffix[1:].lower() in EXTENSIONS

    def _header(self, path: Path, head: bytes) -> tuple[dict[str, str], int, bytes]:
        ext = path.suffix[1:]
        if len(head) == 0:
            raise RejectedFile("empty file")
        fields, end, plain = _parsed_head(head, ext)
        for key in ("full_filename", "sensor_list_crc"):
            if key not in fields:
                raise RejectedFile(f"malformed header: no {key} line")
        if not CRC.fullmatch(fields["sensor_list_crc"]):  # it names a cache file: never a path
            raise RejectedFile(f"malformed header: sensor_list_crc is {fields['sensor_list_crc'][:40]!r}, not 8 hex digits")
        header_counts(fields)
        return fields, end, plain

    def identify(self, path: Path, head: bytes) -> LogIdentity:
        fields, _, _ = self._header(path, head)
        ext = path.suffix[1:].lower()
        parsed = parse_long_name(fields["full_filename"])
        glider, key = parsed if parsed else (None, ())
        return LogIdentity(
            path=path,
            adapter=self.name,
            segment=fields["full_filename"],
            ext=ext,
            kind=kind_of_ext(fields.get("filename_extension", ext)),
            glider=glider,
            order_key=key,
            fileopen_s=fileopen_to_unix(fields.get("fileopen_time", "")),
            header=fields,
        )

    def read(self, ident: LogIdentity, ctx: ReadContext) -> DecodedLog:
        path = ident.path
        raw = path.read_bytes()
        plain = plain_bytes(raw, ident.ext)  # walks every LZ4 block: damage gets a reason here
        fields, end = parse_ascii_header(plain)
        total, per_cycle, state_bytes = header_counts(fields)
        factored = fields.get("sensor_list_factored", "0").strip() == "1"
        crc = fields["sensor_list_crc"]
        cache_dir = ctx.scratch_cache  # an inline list: the decoder writes its cache here, never in the inputs
        if factored:
            cache_dir = cache.materialise(crc, cache.find_cache(crc, path, ctx.cache_dirs), ctx.scratch_cache)
            listing, where = (cache_dir / f"{crc.lower()}.cac").read_bytes(), f"its cache {crc.lower()}.cac"
        else:
            listing, where = plain[end:self._data_offset(plain, end, total) - KNOWN_BYTES_LEN], "its inline sensor list"
        cache.check_sensor_list(listing, total, per_cycle, where)  # the decoder sizes buffers from it
        import xarray_dbd  # here, not at the top: `libraries`

        lz4 = plain is not raw  # plain_bytes gives the file itself when it is not LZ4-framed
        misnamed = lz4 != is_compressed(ident.ext)  # the decoder goes by the name
        decode = path
        if misnamed:  # a copy under the name its content has, in the run's scratch space
            swapped = ident.ext[0] + ("cd" if lz4 else "bd")
            fd, name = tempfile.mkstemp(suffix=f".{swapped}", dir=ctx.scratch_cache)
            with os.fdopen(fd, "wb") as f:
                f.write(raw)
            decode = Path(name)
        try:
            result = xarray_dbd.read_dbd_file(str(decode), cache_dir=str(cache_dir), skip_first_record=False)
        except (RuntimeError, ValueError, UnicodeDecodeError) as exc:  # its words for data it cannot read
            raise RejectedFile(f"xarray-dbd could not decode it: {str(exc).replace(str(decode) + ': ', '')}") from None
        finally:
            if misnamed:
                decode.unlink(missing_ok=True)

        names = list(result["sensor_names"])
        if len(names) != per_cycle:  # a cache of the right name but the wrong list decodes to garbage
            where = f"its cache {crc.lower()}" if factored else "its inline sensor list"
            raise RejectedFile(f"{where} gives {len(names)} sensors in the file but the header says "
                               f"sensors_per_cycle {per_cycle} (a damaged or foreign cache)")
        units = list(result["sensor_units"])
        sizes = [int(s) for s in result["sensor_sizes"]]
        n = int(result["n_records"])
        flags = []
        if misnamed:
            flags.append(f"named .{ident.ext} but {'LZ4-compressed' if lz4 else 'not compressed'}: "
                         "read as its content is")
        got = cache.list_crc(listing)
        if got != crc.lower():  # two lines swapped decode silently, each under the other's name
            flags.append(f"{where} is not what the header's sensor_list_crc {crc.lower()} names (its CRC is "
                         f"{got}): edited, or another list? values may stand under the wrong names")

        data_start = self._data_offset(plain, end, 0 if factored else total)
        data_len = len(plain) - data_start
        known = plain[data_start - KNOWN_BYTES_LEN : data_start]
        byte_order = {b"\x12\x34": "big", b"\x34\x12": "little"}.get(known[2:4], "unknown")
        columns = result["columns"]
        decoded = decoded_to_arrow(names, columns)
        data = np.frombuffer(plain, dtype=np.uint8, offset=min(data_start, len(plain)))
        left = undecoded_bytes(data, n, state_bytes, np.asarray(sizes), decoded.last, decoded.last_unset, byte_order)
        if left is None:  # not walkable: at most tag + state bytes + each value set per cycle were read
            upper = n * (1 + state_bytes) + int(np.dot(decoded.counts, sizes))
            left = data_len - upper if data_len > upper + 1 else 0
        if left:
            flags.append(
                f"corrupt tail: {left} bytes after record {max(n - 1, 0)} could not be decoded; "
                f"kept the {max(n - 1, 0)} good records before it"
            )
        elif byte_order == "big" and data_end(data) == len(data):
            # big-endian firmware closes every log with 'X' (every big-endian real log we hold but
            # the one with a corrupt tail; one repository's copy has a newline after it); little-
            # endian logs end with their last record
            flags.append(f"no end-of-data marker: a big-endian log ends with 'X' and this one does not, so it "
                         f"may be cut short at a record boundary (a partial transfer?); kept its {max(n - 1, 0)} records")
        as_dict = {name: col[1:] for name, col in zip(names, columns) if name in TIME_SENSORS}
        if not any(k in as_dict for k in TIME_SENSORS):
            raise RejectedFile("no m_present_time or sci_m_present_time sensor in the file")
        seconds = merged_time(as_dict)
        time = time_from_seconds(seconds)
        table = decoded.table.add_column(0, pa.field("time", time.type, nullable=time.null_count > 0), time)
        flags.extend(clock_flags(seconds))
        flags.extend(name_flags(names))
        return DecodedLog(
            table=table,
            sensors=list(zip(names, units, sizes)),
            header=fields,
            flags=flags,
            metadata={"byte_order": byte_order},
        )

    @staticmethod
    def _data_offset(plain: bytes, end: int, inline_lines: int) -> int:
        """Offset of the first cycle: past the header, the inline sensor list's lines, and the known bytes."""
        pos = end
        for _ in range(inline_lines):
            nl = plain.find(b"\n", pos)
            if nl < 0:
                break
            pos = nl + 1
        return pos + KNOWN_BYTES_LEN
