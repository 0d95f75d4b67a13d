#!/usr/bin/env python3
"""Contact sheet: tiles PNG images into one PNG, in the order given.

    tools/contact_sheet.py OUT.png TILE COLUMNS IMAGE.png...

Each image is box-filtered down (or repeated up) to TILE×TILE pixels and placed left to right,
top to bottom, COLUMNS a row, with a 2-pixel dark grey gutter. Only the standard library is
used: it reads the 8-bit RGB/RGBA/grey, non-interlaced PNGs that `ivray render` writes, and a
file it cannot read becomes a red tile (the gallery's page names the error).
"""
import struct
import sys
import zlib

GUTTER = 2
GUTTER_RGB = (40, 40, 40)


def read_png(path):
    """(width, height, rows of RGB bytes) of an 8-bit non-interlaced PNG."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    pos, idat, hdr = 8, [], None
    while pos + 8 <= len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            hdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    if hdr is None:
        raise ValueError("no IHDR")
    w, h, depth, color, _, _, interlace = hdr
    channels = {0: 1, 2: 3, 4: 2, 6: 4}.get(color)
    if depth != 8 or channels is None or interlace != 0:
        raise ValueError("unsupported PNG layout")
    raw = zlib.decompress(b"".join(idat))
    stride = w * channels
    rows, prev = [], bytearray(stride)
    for y in range(h):
        ftype = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1 : (y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - channels] if i >= channels else 0
            b = prev[i]
            c = prev[i - channels] if i >= channels else 0
            if ftype == 1:
                line[i] = (line[i] + a) & 255
            elif ftype == 2:
                line[i] = (line[i] + b) & 255
            elif ftype == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif ftype == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pred) & 255
        prev = line
        if channels == 3:
            rows.append(bytes(line))
        else:
            rgb = bytearray()
            for x in range(w):
                px = line[x * channels : (x + 1) * channels]
                rgb += bytes(px[:3]) if channels >= 3 else bytes([px[0]] * 3)
            rows.append(bytes(rgb))
    return w, h, rows


def tile(path, size):
    """The image as size×size RGB rows (box filter: mean of the source pixels of each cell)."""
    try:
        w, h, rows = read_png(path)
    except (OSError, ValueError, zlib.error, struct.error):
        return [bytes([160, 30, 30]) * size for _ in range(size)]
    out = []
    for ty in range(size):
        y0, y1 = ty * h // size, max(ty * h // size + 1, (ty + 1) * h // size)
        line = bytearray()
        for tx in range(size):
            x0, x1 = tx * w // size, max(tx * w // size + 1, (tx + 1) * w // size)
            acc, n = [0, 0, 0], 0
            for y in range(y0, min(y1, h)):
                r = rows[y]
                for x in range(x0, min(x1, w)):
                    acc[0] += r[3 * x]
                    acc[1] += r[3 * x + 1]
                    acc[2] += r[3 * x + 2]
                    n += 1
            line += bytes(v // max(n, 1) for v in acc)
        out.append(bytes(line))
    return out


def write_png(path, w, h, rows):
    raw = b"".join(b"\x00" + r for r in rows)

    def chunk(kind, body):
        crc = zlib.crc32(kind + body) & 0xFFFFFFFF
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", crc)

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 9)))
        f.write(chunk(b"IEND", b""))


def main(argv):
    if len(argv) < 5:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    out, size, cols, images = argv[1], int(argv[2]), int(argv[3]), argv[4:]
    if size < 1 or cols < 1:
        print("contact_sheet: TILE and COLUMNS must be positive", file=sys.stderr)
        return 2
    nrows = (len(images) + cols - 1) // cols
    width = cols * size + (cols + 1) * GUTTER
    height = nrows * size + (nrows + 1) * GUTTER
    gut = bytes(GUTTER_RGB)
    canvas = [bytearray(gut * width) for _ in range(height)]
    for i, path in enumerate(images):
        r, c = divmod(i, cols)
        x0 = GUTTER + c * (size + GUTTER)
        y0 = GUTTER + r * (size + GUTTER)
        for dy, line in enumerate(tile(path, size)):
            canvas[y0 + dy][3 * x0 : 3 * (x0 + size)] = line
    write_png(out, width, height, [bytes(r) for r in canvas])
    print(f"contact_sheet: {len(images)} images, {cols}×{nrows} tiles of {size}² → {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
