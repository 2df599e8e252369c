"""The picture options `render` and `run --image` share: framing and annotations
(:func:`taichi_dem.render.render_run`)."""
from __future__ import annotations

FRAMINGS = ("container", "material")   # as taichi_dem.render.frames.FRAMINGS (not imported: no Taichi here)


def add_picture_args(p, what: str = "the image") -> None:
    """--framing, --time-stamp, --scale-bar, --color-bar and --annotate (all three) on parser ``p``."""
    p.add_argument("--framing", choices=FRAMINGS, default="container",
                   help=f"frame {what} on the whole container (default) or on the material (the particles)")
    p.add_argument("--time-stamp", action="store_true", help="write the simulated time in a band below")
    p.add_argument("--scale-bar", action="store_true", help="a scale bar of a round length in a band below")
    p.add_argument("--color-bar", action="store_true",
                   help="the colour scale at the right (speed: a colour bar in m/s; species, tag: a legend)")
    p.add_argument("--annotate", action="store_true", help="all three: --time-stamp --scale-bar --color-bar")


def picture_kwargs(args) -> dict:
    """The keyword arguments of render_run the options ask for."""
    a = bool(getattr(args, "annotate", False))
    return dict(framing=args.framing, time_stamp=a or args.time_stamp, scale_bar=a or args.scale_bar,
                color_bar=a or args.color_bar)
