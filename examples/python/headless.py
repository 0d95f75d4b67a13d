"""Render a CAD part's .iv file headless: no display, no OpenGL context, no X server.

    python examples/python/headless.py [SCENE.iv] [OUT_DIR]

SCENE defaults to bracket.iv beside this script: a part written by hand in the layout FreeCAD's
Part workbench uses for a solid (faces, edges and vertices of each object in one Separator);
its header comment says how it differs from a file FreeCAD exports. The script loads the
scene once, renders a front view and a turntable of four orbit views, ray traced with 4
samples a pixel, and writes them as PNG files with Python's standard library alone (zlib),
so nothing but ivray and numpy is needed.
"""

import pathlib
import struct
import sys
import time
import zlib

import numpy as np

import ivray


def write_png(path, image):
    """Writes a float image (H, W, 3) in [0, 1] as an 8-bit RGB PNG (rounded as ivray does)."""
    rgb = (np.clip(image, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    height, width, _ = rgb.shape
    # Each PNG row starts with its filter type (0: none).
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(height))

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw, 9))
    pathlib.Path(path).write_bytes(png + chunk(b"IEND", b""))


def main():
    here = pathlib.Path(__file__).resolve().parent
    scene_path = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else here / "bracket.iv"
    out_dir = pathlib.Path(sys.argv[2]) if len(sys.argv) > 2 else pathlib.Path(".")
    out_dir.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    scene = ivray.Scene.load(scene_path)  # read, lowered and built once
    print(f"loaded {scene!r} in {time.perf_counter() - start:.3f} s")

    # CAD parts have no camera of their own: the viewer's view-all frames them.
    settings = dict(size=(640, 480), spp=4, sampler="jittered", shading="raytrace",
                    background=(1.0, 1.0, 1.0))
    front = scene.render(**settings, camera={"azimuth": 30, "elevation": 25})
    write_png(out_dir / "part.png", front)
    print(f"wrote {out_dir / 'part.png'}")

    for i, azimuth in enumerate(range(0, 360, 90)):
        start = time.perf_counter()
        view = scene.render(**settings, camera={"azimuth": azimuth, "elevation": 20})
        name = out_dir / f"turntable_{i}.png"
        write_png(name, view)
        print(f"wrote {name} (azimuth {azimuth}°) in {time.perf_counter() - start:.2f} s")


if __name__ == "__main__":
    main()
