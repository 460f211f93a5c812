"""A tiny deterministic PNG codec (numpy + zlib, no imaging library).

:func:`encode_png` writes 8-bit grey, RGB or RGBA and 16-bit grey images with PNG's *Up*
filter on every row and a fixed zlib level, and no time or text chunks, so the same array
always gives the same bytes (with the same zlib).  :func:`decode_png` reads those files fast
(vectorised) and hands any other PNG (palette, interlaced, other filters) to Pillow, which
matplotlib already depends on.
"""

from __future__ import annotations

import io
import struct
import zlib
from typing import Any

import numpy as np

from sgbot.base.files import read_bytes

__all__ = ["encode_png", "decode_png", "read_png", "PNG_SIGNATURE"]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOUR_TYPE = {1: 0, 3: 2, 4: 6}  # channels -> PNG colour type
_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}  # PNG colour type -> channels


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


def encode_png(image: Any, *, level: int = 6) -> bytes:
    """PNG bytes of ``image``: (H, W) uint8 or uint16 (grey), (H, W, 3) uint8 (RGB) or
    (H, W, 4) uint8 (RGBA).

    Raises:
        ValueError: naming ``image`` for another shape or dtype.
    """
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in _COLOUR_TYPE or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"image: expected (H, W), (H, W, 3) or (H, W, 4), got shape {np.shape(image)}")
    if a.dtype == np.uint16 and a.shape[2] == 1:
        depth = 16
        raw = a.astype(">u2").view(np.uint8).reshape(a.shape[0], -1)
    elif a.dtype == np.uint8:
        depth = 8
        raw = np.ascontiguousarray(a).reshape(a.shape[0], -1)
    else:
        raise ValueError(
            f"image: expected uint8 (or uint16 grey), got {a.dtype} with {a.shape[2]} channel(s)"
        )
    h, w = a.shape[:2]
    filtered = raw.copy()
    filtered[1:] -= raw[:-1]  # Up filter: each byte minus the byte above (mod 256)
    body = np.empty((h, raw.shape[1] + 1), dtype=np.uint8)
    body[:, 0] = 2
    body[:, 1:] = filtered
    ihdr = struct.pack(">IIBBBBB", w, h, depth, _COLOUR_TYPE[a.shape[2]], 0, 0, 0)
    return (
        PNG_SIGNATURE
        + _chunk(b"IHDR", ihdr)
        + _chunk(b"IDAT", zlib.compress(body.tobytes(), level))
        + _chunk(b"IEND", b"")
    )


def decode_png(data: bytes, *, where: str = "png") -> np.ndarray:
    """The array of PNG bytes: (H, W) for grey (uint8 or uint16), (H, W, 3|4) uint8 otherwise.

    Raises:
        ValueError: naming ``where`` when the bytes are not a readable PNG.
    """
    if not data.startswith(PNG_SIGNATURE):
        raise ValueError(f"{where}: not a PNG file")
    pos = len(PNG_SIGNATURE)
    header: tuple[int, ...] | None = None
    idat: list[bytes] = []
    try:
        while pos < len(data):
            (n,) = struct.unpack(">I", data[pos : pos + 4])
            kind = data[pos + 4 : pos + 8]
            body = data[pos + 8 : pos + 8 + n]
            if len(body) != n:
                raise ValueError("truncated chunk")
            pos += 12 + n
            if kind == b"IHDR":
                header = struct.unpack(">IIBBBBB", body)
            elif kind == b"IDAT":
                idat.append(body)
            elif kind == b"IEND":
                break
        if header is None:
            raise ValueError("no IHDR chunk")
        w, h, depth, ctype, _, _, interlace = header
        simple = (
            interlace == 0 and depth in (8, 16) and ctype in _CHANNELS and not (depth == 16 and ctype != 0)
        )
        if simple:
            ch = _CHANNELS[ctype]
            rowbytes = w * ch * depth // 8
            raw = np.frombuffer(zlib.decompress(b"".join(idat)), dtype=np.uint8)
            if raw.size != h * (rowbytes + 1):
                raise ValueError("image data has the wrong length")
            rows = raw.reshape(h, rowbytes + 1)
            filters = rows[:, 0]
            if np.all((filters == 0) | (filters == 2)):
                px = rows[:, 1:].copy()
                for r in range(1, h):
                    if filters[r] == 2:
                        px[r] += px[r - 1]
                if depth == 16:
                    out = px.view(">u2").astype(np.uint16).reshape(h, w)
                else:
                    out = px.reshape(h, w, ch)
                    if ch == 1:
                        out = out[:, :, 0]
                return np.ascontiguousarray(out)
    except (ValueError, struct.error, zlib.error) as exc:
        raise ValueError(f"{where}: cannot decode PNG ({exc})") from None
    return _decode_with_pillow(data, where)


def _decode_with_pillow(data: bytes, where: str) -> np.ndarray:
    try:
        from PIL import Image  # deferred: Pillow only for PNGs the built-in decoder does not read
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        raise ValueError(f"{where}: this PNG needs Pillow to decode (pip install pillow)") from None
    try:
        with Image.open(io.BytesIO(data)) as im:
            if im.mode == "P":
                im = im.convert("RGBA" if "transparency" in im.info else "RGB")
            arr = np.asarray(im)
    except Exception as exc:  # Pillow raises many types
        raise ValueError(f"{where}: cannot decode PNG ({exc})") from None
    if arr.dtype == np.int32 or arr.dtype == np.uint32:  # Pillow's "I" mode for 16-bit grey
        arr = arr.astype(np.uint16)
    return np.ascontiguousarray(arr)


def read_png(path: Any) -> np.ndarray:
    """:func:`decode_png` of a file; ValueError names the file when it cannot be read."""
    return decode_png(read_bytes(path), where=str(path))
