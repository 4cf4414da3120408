"""The built-in route under every condition
========================================

Render the built-in route and save a montage of a few places under every condition.

    python examples/route_montage.py [--out route_montage.png] [--frames 40] [--show]
"""

import argparse

from spacp._imaging import image_grid
from spacp._io import write_image
from spacp.datasets import make_route


def main(argv=None):
    parser = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    parser.add_argument("--out", default="route_montage.png")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--size", type=int, nargs=2, default=(240, 427), metavar=("H", "W"))
    parser.add_argument("--show", action="store_true",
                        help="also draw the montage with matplotlib (the docs' gallery does)")
    args = parser.parse_args(argv)
    route = make_route(n_frames=args.frames, image_size=tuple(args.size), random_state=0)
    places = [0, args.frames // 2, args.frames - 1]
    grid = image_grid([[route[c][i] for c in route.conditions] for i in places],
                      col_labels=list(route.conditions), row_labels=[f"place {i}" for i in places])
    write_image(args.out, grid)
    print(f"wrote {args.out}")
    if args.show:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(10, 10 * grid.shape[0] / grid.shape[1]))
        ax.imshow(grid)
        ax.set_axis_off()


if __name__ == "__main__":
    main()
