"""A minimal OpenEXR codec for the authors' segmentation masks (``*_seg.exr``).

Reads and writes single-part scanline images with UINT, HALF or FLOAT channels, uncompressed
or zlib-compressed (``ZIPS``: one line per block, ``ZIP``: 16 lines), which is what renderers
such as NViSII write by default.  Other compressions (PIZ, PXR24, B44, DWA) and tiled or deep
images raise a ValueError naming the file.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping
from typing import Any

import numpy as np

from sgbot.base.files import read_bytes

__all__ = ["read_exr", "decode_exr", "encode_exr"]

_MAGIC = b"\x76\x2f\x31\x01"
_TYPES = {0: np.dtype("<u4"), 1: np.dtype("<f2"), 2: np.dtype("<f4")}
_TYPE_OF = {np.dtype("uint32"): 0, np.dtype("float16"): 1, np.dtype("float32"): 2}
_COMPRESSION = {0: ("none", 1), 2: ("zips", 1), 3: ("zip", 16)}


def _cstr(data: bytes, pos: int) -> tuple[str, int]:
    end = data.index(b"\x00", pos)
    return data[pos:end].decode("latin-1"), end + 1


def _unpredict(block: bytes) -> bytes:
    """Undo the EXR zip predictor and byte interleaving."""
    t = np.frombuffer(block, dtype=np.uint8).astype(np.int64)
    if t.size == 0:
        return b""
    d = t.copy()
    d[1:] -= 128
    t = np.cumsum(d) % 256
    half = (t.size + 1) // 2
    out = np.empty(t.size, dtype=np.uint8)
    out[0::2] = t[:half]
    out[1::2] = t[half:]
    return out.tobytes()


def _predict(raw: bytes) -> bytes:
    r = np.frombuffer(raw, dtype=np.uint8)
    t = np.concatenate([r[0::2], r[1::2]]).astype(np.int64)
    e = t.copy()
    e[1:] = (t[1:] - t[:-1] + 128) % 256
    return e.astype(np.uint8).tobytes()


def decode_exr(data: bytes, *, where: str = "exr") -> dict[str, np.ndarray]:
    """``{channel name: (H, W) array}`` of EXR bytes (see the module docstring).

    Raises:
        ValueError: naming ``where`` for anything this reader does not handle.
    """
    try:
        if data[:4] != _MAGIC:
            raise ValueError("not an OpenEXR file")
        version = struct.unpack("<I", data[4:8])[0]
        if version & 0xFF != 2 or version & 0x1E00:
            raise ValueError(
                "only single-part scanline images are supported (tiled, deep or multi-part found)"
            )
        pos = 8
        attrs: dict[str, tuple[str, bytes]] = {}
        while data[pos] != 0:
            name, pos = _cstr(data, pos)
            kind, pos = _cstr(data, pos)
            (size,) = struct.unpack("<i", data[pos : pos + 4])
            attrs[name] = (kind, data[pos + 4 : pos + 4 + size])
            pos += 4 + size
        pos += 1
        chans: list[tuple[str, int]] = []
        raw = attrs["channels"][1]
        p = 0
        while raw[p] != 0:
            cname, p = _cstr(raw, p)
            ptype, _, xs, ys = struct.unpack("<iB3xii", raw[p : p + 16])
            if (xs, ys) != (1, 1):
                raise ValueError(f"channel {cname!r} is subsampled")
            chans.append((cname, ptype))
            p += 16
        comp = attrs["compression"][1][0]
        if comp not in _COMPRESSION:
            raise ValueError(f"compression {comp} is not supported (only none, ZIPS, ZIP)")
        _, lines = _COMPRESSION[comp]
        x0, y0, x1, y1 = struct.unpack("<iiii", attrs["dataWindow"][1])
        w, h = x1 - x0 + 1, y1 - y0 + 1
        nblocks = (h + lines - 1) // lines
        offsets = struct.unpack(f"<{nblocks}Q", data[pos : pos + 8 * nblocks])
        out = {c: np.zeros((h, w), dtype=_TYPES[t]) for c, t in chans}
        order = sorted(chans)
        for off in offsets:
            y, size = struct.unpack("<ii", data[off : off + 8])
            block = data[off + 8 : off + 8 + size]
            n = min(lines, y1 - y + 1)
            expect = n * w * sum(_TYPES[t].itemsize for _, t in order)
            if comp != 0 and size < expect:
                block = _unpredict(zlib.decompress(block))
            if len(block) != expect:
                raise ValueError(f"block at line {y} has {len(block)} bytes, expected {expect}")
            q = 0
            for r in range(n):
                for cname, t in order:
                    nbytes = w * _TYPES[t].itemsize
                    out[cname][y - y0 + r] = np.frombuffer(block[q : q + nbytes], dtype=_TYPES[t])
                    q += nbytes
        return out
    except ValueError as exc:
        raise ValueError(f"{where}: cannot decode EXR ({exc})") from None
    except (KeyError, IndexError, struct.error, zlib.error) as exc:
        raise ValueError(f"{where}: cannot decode EXR (malformed: {type(exc).__name__} {exc})") from None


def read_exr(path: Any) -> dict[str, np.ndarray]:
    """:func:`decode_exr` of a file."""
    return decode_exr(read_bytes(path), where=str(path))


def _attr(name: str, kind: str, value: bytes) -> bytes:
    return name.encode() + b"\x00" + kind.encode() + b"\x00" + struct.pack("<i", len(value)) + value


def encode_exr(channels: Mapping[str, np.ndarray], *, compression: str = "zip") -> bytes:
    """EXR bytes of equally shaped (H, W) channels (uint32, float16 or float32);
    ``compression`` ``"none"``, ``"zips"`` or ``"zip"``."""
    codes = {v[0]: k for k, v in _COMPRESSION.items()}
    if compression not in codes:
        raise ValueError(f"compression: expected one of {sorted(codes)}, got {compression!r}")
    if not channels:
        raise ValueError("channels: expected at least one channel")
    arrays = {str(k): np.asarray(v) for k, v in channels.items()}
    shapes = {a.shape for a in arrays.values()}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2:
        raise ValueError(f"channels: expected (H, W) arrays of one shape, got {sorted(shapes)}")
    for k, a in arrays.items():
        if a.dtype not in _TYPE_OF:
            raise ValueError(f"channels[{k!r}]: expected uint32, float16 or float32, got {a.dtype}")
    h, w = next(iter(shapes))
    order = sorted(arrays)
    chlist = (
        b"".join(
            k.encode() + b"\x00" + struct.pack("<iB3xii", _TYPE_OF[arrays[k].dtype], 0, 1, 1) for k in order
        )
        + b"\x00"
    )
    code = codes[compression]
    lines = _COMPRESSION[code][1]
    header = (
        _MAGIC
        + struct.pack("<I", 2)
        + _attr("channels", "chlist", chlist)
        + _attr("compression", "compression", bytes([code]))
        + _attr("dataWindow", "box2i", struct.pack("<iiii", 0, 0, w - 1, h - 1))
        + _attr("displayWindow", "box2i", struct.pack("<iiii", 0, 0, w - 1, h - 1))
        + _attr("lineOrder", "lineOrder", b"\x00")
        + _attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
        + _attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0))
        + _attr("screenWindowWidth", "float", struct.pack("<f", 1.0))
        + b"\x00"
    )
    blocks = []
    for y in range(0, h, lines):
        raw = b"".join(
            arrays[k][r].astype(arrays[k].dtype.newbyteorder("<")).tobytes()
            for r in range(y, min(y + lines, h))
            for k in order
        )
        body = raw if code == 0 else zlib.compress(_predict(raw), 6)
        if code != 0 and len(body) >= len(raw):
            body = raw  # stored uncompressed when zlib does not help (as OpenEXR does)
        blocks.append(struct.pack("<ii", y, len(body)) + body)
    table_at = len(header)
    first = table_at + 8 * len(blocks)
    offsets, at = [], first
    for b in blocks:
        offsets.append(at)
        at += len(b)
    return header + struct.pack(f"<{len(blocks)}Q", *offsets) + b"".join(blocks)
