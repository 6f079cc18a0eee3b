"""Sanity checks of a LAS header before laspy reads further: sizes that cannot be right raise
:class:`ReadError` naming the file (a corrupt VLR count would make laspy read for ever)."""

from __future__ import annotations

from typing import Any

from ..core.errors import ReadError

__all__ = ["check_header", "check_layout", "check_laz_chunks"]


def check_layout(block: bytes, fh: Any, name: str) -> None:
    """Refuse a header whose sizes cannot be right before laspy walks them (a corrupt VLR count
    would make it read past the end of the file for ever)."""
    if len(block) < 227:
        raise ReadError(f"truncated: a LAS header is at least 227 bytes, the file has {len(block)}", name)
    header_size = int.from_bytes(block[94:96], "little")
    point_offset = int.from_bytes(block[96:100], "little")
    n_vlrs = int.from_bytes(block[100:104], "little")
    size = None
    if getattr(fh, "seekable", lambda: False)():
        here = fh.tell()
        size = fh.seek(0, 2) - here
        fh.seek(here)
    if header_size < 227 or point_offset < header_size or (size is not None and point_offset > size):
        raise ReadError(f"bad LAS header: header size {header_size}, point data at byte {point_offset}"
                        + (f" of a {size}-byte file" if size is not None else "") + "; the file is corrupt", name)
    if n_vlrs * 54 > point_offset - header_size:
        raise ReadError(f"bad LAS header: {n_vlrs} VLRs cannot fit in the {point_offset - header_size} bytes "
                        "before the point data; the file is corrupt", name)
    if block[25] >= 4 and header_size >= 247 and len(block) >= 247 and size is not None:
        _check_evlrs(block, fh, name, size)


def _check_evlrs(block: bytes, fh: Any, name: str, size: int) -> None:
    """LAS 1.4 extended VLRs: each must lie inside the file (a corrupt count or length made laspy
    build EVLRs for minutes, past 18 GB of memory)."""
    start = int.from_bytes(block[235:243], "little")
    count = int.from_bytes(block[243:247], "little")
    if count == 0:
        return
    if start + count * 60 > size:
        raise ReadError(f"bad LAS header: {count:,} extended VLRs from byte {start:,} cannot fit in a "
                        f"{size:,}-byte file; the file is corrupt", name)
    here = fh.tell()
    try:
        pos = start
        for i in range(count):
            fh.seek(here + pos)
            head = fh.read(60)
            length = int.from_bytes(head[20:28], "little") if len(head) == 60 else size
            pos += 60 + length
            if pos > size:
                raise ReadError(f"bad LAS file: extended VLR {i + 1} of {count} ends at byte {pos:,}, past the "
                                f"end of the {size:,}-byte file; the file is corrupt", name)
    finally:
        fh.seek(here)


def check_header(header: Any, name: str, size: int | None) -> None:
    fmt = header.point_format
    if size is not None and not header.are_points_compressed:
        need = header.offset_to_point_data + header.point_count * fmt.size
        if size < need:
            have = max(0, (size - header.offset_to_point_data) // max(fmt.size, 1))
            raise ReadError(
                f"truncated: header says {header.point_count} points, file holds {have}; "
                "re-export or re-download the file",
                name,
            )


def check_laz_chunks(block: bytes, fh: Any, name: str) -> None:
    """Refuse a LAZ file whose chunk table cannot be right, before lazrs reads it: a damaged chunk
    count makes lazrs allocate that many entries and abort the process when the allocation fails.
    ``block``: the header's bytes (the first 375, or all the file has); ``fh`` is left where it was."""
    if not block[104] & 0x80 or not getattr(fh, "seekable", lambda: False)():  # not compressed, or a pipe
        return
    here = fh.tell()
    try:
        header_size = int.from_bytes(block[94:96], "little")
        point_offset = int.from_bytes(block[96:100], "little")
        n_vlrs = int.from_bytes(block[100:104], "little")
        count = int.from_bytes(block[107:111], "little")
        if block[25] >= 4 and len(block) >= 255:  # LAS 1.4: the 64-bit count
            count = max(count, int.from_bytes(block[247:255], "little"))
        chunk = None
        pos = here + header_size
        for _ in range(n_vlrs):
            fh.seek(pos)
            vlr = fh.read(54)
            if len(vlr) < 54:
                return
            length = int.from_bytes(vlr[20:22], "little")
            if vlr[2:18].rstrip(b"\0") == b"laszip encoded" and int.from_bytes(vlr[18:20], "little") == 22204:
                data = fh.read(length)
                chunk = int.from_bytes(data[12:16], "little") if len(data) >= 16 else None
                _check_laszip_vlr(data, int.from_bytes(block[105:107], "little"), name)
            pos += 54 + length
        fh.seek(here + point_offset)
        raw = fh.read(8)
        size = fh.seek(0, 2) - here
        table = int.from_bytes(raw, "little", signed=True) if len(raw) == 8 else -1
        if table < 0 or table + 8 > size:  # no table (a streamed writer's -1): lazrs reads chunk by chunk
            return
        fh.seek(here + table)
        version, n_chunks = int.from_bytes(fh.read(4), "little"), int.from_bytes(fh.read(4), "little")
    finally:
        fh.seek(here)
    most = count if chunk in (None, 0, 0xFFFFFFFF) else -(-count // chunk)
    if version != 0 or n_chunks > max(1, most) + 1 or n_chunks > size:
        raise ReadError(f"damaged LAZ chunk table: {n_chunks:,} chunks (version {version}) for {count:,} points"
                        + (f" in chunks of {chunk:,}" if chunk not in (None, 0, 0xFFFFFFFF) else "")
                        + "; the file is corrupt — re-export or re-download it", name)


_MAX_CHUNK_BYTES = 1 << 31  # lazrs allocates a whole chunk; a bigger one is damage, not data


def _check_laszip_vlr(data: bytes, record_length: int, name: str) -> None:
    if len(data) < 34:
        raise ReadError(f"damaged LAZ: the laszip VLR has {len(data)} bytes, it needs at least 34", name)
    chunk = int.from_bytes(data[12:16], "little")
    n_items = int.from_bytes(data[32:34], "little")
    if len(data) < 34 + 6 * n_items:
        raise ReadError(f"damaged LAZ: the laszip VLR lists {n_items} items in {len(data)} bytes", name)
    item_size = sum(int.from_bytes(data[36 + 6 * k : 38 + 6 * k], "little") for k in range(n_items))
    if item_size != record_length:
        raise ReadError(f"damaged LAZ: the laszip VLR's items make {item_size}-byte points, the header says "
                        f"{record_length}; the file is corrupt", name)
    if chunk != 0xFFFFFFFF and chunk * max(item_size, 1) > _MAX_CHUNK_BYTES:
        raise ReadError(f"damaged LAZ: chunks of {chunk:,} points ({chunk * item_size / 2**30:.1f} GiB) cannot be "
                        "right; the file is corrupt — re-export or re-download it", name)
