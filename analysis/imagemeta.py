"""Pixel scale and origin of an image, stored in the PNG itself and in a JSON sidecar.

Contract shared by the renderer (writer) and the image analyses (readers). An image of
width W and height H pixels carries a dict::

    {"format": "taichi-dem-image/1",
     "view": "side" | "front" | "top",
     "axes": ["x", "z"],           # world axes along image columns (left->right) and rows (bottom->top)
     "metres_per_pixel": s,        # square pixels
     "left_m": h0,                 # world coordinate (axes[0]) of the image's left edge
     "top_m": v0,                  # world coordinate (axes[1]) of the image's top edge
     "width": W, "height": H,
     "walls_px": [[u0, v0, u1, v1], ...],  # container lines drawn (pixel centres; optional)
     "wall_thickness_px": t, "wall_bgr": [b, g, r],
     "annotations": {...}, "annotations_px": [[u0, v0, u1, v1], ...],  # time stamp, scale bar,
                                   # colour bar drawn (optional; taichi_dem.render.annotate), boxes inclusive
     ...}

so that the centre of pixel column u (0 = left) and row v (0 = top) lies at
``h = h0 + (u + 0.5) s`` and ``z = v0 - (v + 0.5) s``. The dict is stored as a PNG
``tEXt`` chunk with keyword ``taichi-dem`` and in ``IMAGE.png.json``. The analyses paint the
``walls_px`` lines and the ``annotations_px`` boxes over before they segment (:mod:`analysis.walls`).
Pure Python: no Taichi, no OpenCV needed to read or write it.
"""
from __future__ import annotations

import json
import os
import struct
import zlib

KEYWORD = b"taichi-dem"
FORMAT = "taichi-dem-image/1"
_PNG_SIG = b"\x89PNG\r\n\x1a\n"


def pixel_to_world(meta: dict, u, v):
    """World coordinates (h, z) in metres of pixel centres (u column, v row); arrays or scalars."""
    s = meta["metres_per_pixel"]
    return meta["left_m"] + (u + 0.5) * s, meta["top_m"] - (v + 0.5) * s


def world_to_pixel(meta: dict, h, z):
    """Fractional pixel coordinates (u, v) of world points (h, z) in metres."""
    s = meta["metres_per_pixel"]
    return (h - meta["left_m"]) / s - 0.5, (meta["top_m"] - z) / s - 0.5


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def add_png_text(png: bytes, meta: dict) -> bytes:
    """Return the PNG bytes with a ``tEXt`` chunk holding ``meta`` as JSON (inserted after IHDR)."""
    if not png.startswith(_PNG_SIG):
        raise ValueError("not a PNG stream")
    ihdr_len = struct.unpack(">I", png[8:12])[0]
    end = 8 + 12 + ihdr_len
    text = KEYWORD + b"\x00" + json.dumps(meta, sort_keys=True).encode("latin-1")
    return png[:end] + _chunk(b"tEXt", text) + png[end:]


def read_png_text(path: str) -> dict | None:
    """The metadata dict from a PNG's ``taichi-dem`` tEXt chunk, or None when absent."""
    with open(path, "rb") as f:
        data = f.read()
    if not data.startswith(_PNG_SIG):
        return None
    pos = 8
    while pos + 8 <= len(data):
        length, tag = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if tag == b"tEXt" and body.startswith(KEYWORD + b"\x00"):
            return json.loads(body[len(KEYWORD) + 1:].decode("latin-1"))
        if tag == b"IEND":
            break
        pos += 12 + length
    return None


def write_png(path: str, bgr_image, meta: dict | None) -> None:
    """Write an image (H, W, 3) uint8 BGR as PNG with metadata chunk and ``path + '.json'`` sidecar."""
    import cv2  # local import: reading metadata must not need OpenCV

    ok, buf = cv2.imencode(".png", bgr_image)
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    png = buf.tobytes()
    if meta is not None:
        meta = dict(meta, format=FORMAT, width=int(bgr_image.shape[1]), height=int(bgr_image.shape[0]))
        png = add_png_text(png, meta)
        with open(path + ".json", "w") as f:
            json.dump(meta, f, indent=1, sort_keys=True)
    with open(path, "wb") as f:
        f.write(png)


def read_meta(path: str) -> dict | None:
    """Metadata of an image: the PNG chunk if present, else the JSON sidecar, else None."""
    meta = read_png_text(path) if path.lower().endswith(".png") else None
    if meta is None and os.path.exists(path + ".json"):
        with open(path + ".json") as f:
            meta = json.load(f)
    return meta
