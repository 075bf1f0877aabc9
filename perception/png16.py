"""A small 16-bit grayscale PNG codec, so depth frames read and write where Pillow is not installed
(Pillow, where present, reads them faster)."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from goalscene.domain.errors import InputFileError, SceneFormatError

__all__ = ["read_png16", "write_png16"]


def _png_unfilter(raw: bytes, height: int, stride: int, bpp: int) -> np.ndarray:
    data = np.frombuffer(raw, dtype=np.uint8)
    out = np.zeros((height, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    pos = 0
    for y in range(height):
        ftype = data[pos]
        line = data[pos + 1 : pos + 1 + stride].astype(np.int32)
        pos += 1 + stride
        if ftype == 0:
            cur = line
        elif ftype == 2:
            cur = (line + prev) & 0xFF
        elif ftype in (1, 3, 4):
            cur = line.copy()
            for x in range(stride):
                a = cur[x - bpp] if x >= bpp else 0
                b = prev[x]
                if ftype == 1:
                    pred = a
                elif ftype == 3:
                    pred = (a + b) >> 1
                else:
                    c = prev[x - bpp] if x >= bpp else 0
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if (pa <= pb and pa <= pc) else (b if pb <= pc else c)
                cur[x] = (cur[x] + pred) & 0xFF
        else:
            raise SceneFormatError(f"PNG filter type {ftype} is not valid")
        out[y] = cur
        prev = cur
    return out


def read_png16(path: Path) -> np.ndarray:
    """A 16-bit grayscale PNG (a depth image: 8 bits hold no useful range) as (H, W) uint16;
    SceneFormatError for any other image (a JPEG or TIFF named .png, colour, 8 bits, a palette)."""
    path = Path(path)
    try:
        blob = path.read_bytes()
    except OSError as exc:
        raise InputFileError(f"cannot read {path}: {exc.strerror or exc}") from None
    if blob[:8] != b"\x89PNG\r\n\x1a\n" or blob[12:16] != b"IHDR" or len(blob) < 33:
        raise SceneFormatError(f"{path}: not a PNG file")
    bits, colour = blob[24], blob[25]
    if (bits, colour) != (16, 0):
        raise SceneFormatError(
            f"{path}: a depth PNG must be 16-bit grayscale, got {bits}-bit colour type {colour} "
            "(0 gray, 2 RGB, 3 palette, 4 gray+alpha, 6 RGBA)"
        )
    try:
        from PIL import Image  # fast path where Pillow is installed

        with Image.open(path) as im:
            arr = np.array(im)
        if arr.ndim != 2:
            raise SceneFormatError(f"{path}: depth PNG must be single-channel, got shape {arr.shape}")
        return arr.astype(np.uint16)
    except ImportError:
        pass
    except SceneFormatError:
        raise
    except Exception as exc:  # Pillow's own decode errors
        raise SceneFormatError(f"{path}: not a readable PNG ({exc})") from None
    if blob[:8] != b"\x89PNG\r\n\x1a\n":
        raise SceneFormatError(f"{path}: not a PNG file")
    pos, idat, hdr = 8, [], None
    while pos < len(blob):
        (n,) = struct.unpack(">I", blob[pos : pos + 4])
        kind = blob[pos + 4 : pos + 8]
        body = blob[pos + 8 : pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            hdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    if hdr is None:
        raise SceneFormatError(f"{path}: PNG without a header")
    w, h, bit_depth, color, _, _, interlace = hdr
    if color != 0 or bit_depth not in (8, 16) or interlace:
        raise SceneFormatError(f"{path}: depth PNG must be 8/16-bit grayscale, non-interlaced")
    bpp = bit_depth // 8
    rows = _png_unfilter(zlib.decompress(b"".join(idat)), h, w * bpp, bpp)
    if bpp == 2:
        return rows.reshape(h, w, 2).astype(np.uint16) @ np.array([256, 1], dtype=np.uint16)
    return rows.astype(np.uint16)


def write_png16(path: Path, image: np.ndarray) -> None:
    """Write (H, W) uint16 as a 16-bit grayscale PNG (no filtering, zlib level 6)."""
    img = np.asarray(image, dtype=">u2")
    h, w = img.shape

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))
    blob = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw, 6))
        + chunk(b"IEND", b"")
    )
    Path(path).write_bytes(blob)
