"""Tile PNG images into one (two columns): the README picture is ``make demo``'s out/examples.png."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from c3rc_reflections.addon.cli.png import read_png, write_png


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("images", nargs="+", type=Path)
    args = parser.parse_args()
    tiles = [read_png(p)[..., :3] for p in args.images]
    h = max(t.shape[0] for t in tiles)
    w = max(t.shape[1] for t in tiles)
    tiles += [np.zeros((h, w, 3), np.uint8)] * (len(tiles) % 2)
    padded = [np.pad(t, ((0, h - t.shape[0]), (0, w - t.shape[1]), (0, 0))) for t in tiles]
    rows = [np.concatenate(padded[i : i + 2], axis=1) for i in range(0, len(padded), 2)]
    write_png(args.out, np.concatenate(rows, axis=0))
    print(args.out)


if __name__ == "__main__":
    main()
