"""The ``spacp`` command line: a thin layer over the library's functions."""

import argparse
import sys
from pathlib import Path

from ._version import __version__


def _size(text):
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HEIGHTxWIDTH such as 120x214, got {text!r}")
    return h, w


def _cmd_route(args):
    import numpy as np

    from ._imaging import image_grid
    from ._io import write_image
    from ._progress import Progress
    from .datasets import make_route

    route = make_route(
        n_frames=args.n_frames, image_size=args.size, conditions=args.conditions,
        random_state=args.seed, lazy=True,
    )
    out = Path(args.out)
    written = skipped = 0
    with Progress(route.n_frames, "route", enabled=not args.quiet) as bar:
        for i in range(route.n_frames):
            for c in route.conditions:  # frame-major: the conditions share the geometry
                path = out / c / f"{route[c].names[i]}.png"
                if path.exists():  # an earlier, interrupted run wrote it
                    skipped += 1
                else:
                    write_image(path, route[c][i])
                    written += 1
            bar.update()
    places = np.unique(np.linspace(0, route.n_frames - 1, min(4, route.n_frames)).astype(int))
    grid = image_grid(
        [[route[c][i] for c in route.conditions] for i in places],
        col_labels=list(route.conditions), row_labels=[f"place {i}" for i in places],
    )
    write_image(out / "montage.png", grid)
    print(f"wrote {written} frames ({skipped} already there) of {len(route.conditions)} "
          f"conditions to {out}/<condition>/, and {out / 'montage.png'}")
    return 0


def _cmd_extract(args):
    from .datasets import extract_frames

    files = extract_frames(
        args.video, args.out_dir, fps=args.fps, start=args.start, duration=args.duration,
        size=args.size, verbose=0 if args.quiet else 1,
    )
    print(f"{len(files)} frames in {args.out_dir}")
    return 0


def build_parser():
    """The argument parser of the ``spacp`` command (used by the docs and the tests)."""
    parser = argparse.ArgumentParser(
        prog="spacp",
        description="Superpixel-based appearance change prediction for place recognition "
        "across seasons.",
    )
    parser.add_argument("--version", action="version", version=f"spacp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("route", help="write the built-in route to a folder (and a montage)",
                       description="Render the built-in route: one folder of PNG frames per "
                       "condition, frame i of every condition showing place i, and montage.png.")
    p.add_argument("--out", default="spacp-route", help="output folder (default: spacp-route)")
    p.add_argument("--n-frames", type=int, default=200, help="frames per condition (default: 200)")
    p.add_argument("--size", type=_size, default=(240, 427),
                   help="HEIGHTxWIDTH of the frames (default: 240x427)")
    p.add_argument("--conditions", nargs="+", default=["spring", "summer", "fall", "winter", "night"],
                   choices=["spring", "summer", "fall", "winter", "night"], metavar="CONDITION")
    p.add_argument("--seed", type=int, default=0, help="random seed of the route (default: 0)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_route)

    p = sub.add_parser("extract-frames", help="extract frames from a video by timestamp",
                       description="Extract frames at a fixed rate as the paper's avconv "
                       "recipes (training/validation: --fps 2 --start 02:02:00 --duration 1800; "
                       "test: --fps 0.1). A rerun skips frames already written.")
    p.add_argument("video")
    p.add_argument("out_dir")
    p.add_argument("--fps", type=float, default=2.0)
    p.add_argument("--start", default="0", help="seconds or HH:MM:SS (default: 0)")
    p.add_argument("--duration", default=None, help="seconds or HH:MM:SS (default: the rest)")
    p.add_argument("--size", default="854x480", help="WIDTHxHEIGHT (default: 854x480)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_extract)
    return parser


def main(argv=None):
    """Run the ``spacp`` command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"spacp {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
