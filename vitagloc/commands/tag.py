"""`vitagloc tag`: printable markers (VITag, ArUco, AprilTag) as a PDF sheet, SVG or PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

from vitagloc.choices import VITAG
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    FAMILY,
    Choice,
    IdList,
    Length,
    Number,
    OutputFile,
)
from vitagloc.errors import UserError
from vitagloc.frontends import marker_print

FORMATS = (".pdf", ".svg", ".png")
TAG_SIZE = Length(0.01, 1.0)
"""A printed marker's side: 1 cm to 1 m (bigger ones are not printed on a desk printer)."""
PAGE = Choice(("auto", *marker_print.PAGES_MM))


def register(sub: Subparsers) -> None:
    """Add the `tag` command."""
    p = sub.add_parser(
        "tag",
        help="print markers: VITag, ArUco or AprilTag, as a PDF sheet, SVG or PNG",
        description=(
            "Render markers at their exact printed size. A PDF is a sheet of every given id, "
            "each with a dashed cut line around its quiet zone and its family, id and size "
            "printed beside it, at the paper's exact size: print it at 100 % (actual size), "
            "never fit-to-page, and check the 100 mm bar at the foot of the page with a ruler. "
            "SVG and PNG hold one marker with its quiet zone."
        ),
        epilog="examples: vitagloc tag 7 · vitagloc tag 0-11 --page letter · "
        "vitagloc tag 3 --family aruco:DICT_4X4_50 --size 10cm --out m3.svg",
    )
    p.add_argument(
        "ids",
        nargs="+",
        type=IdList(),
        metavar="ID",
        help="marker ids: 7, a range 0-11, or a list 1,5,9-12 (VITag: 0..2186)",
    )
    p.add_argument(
        "--family",
        type=FAMILY,
        default=VITAG,
        metavar="FAMILY",
        help="vitag, aruco:DICT_4X4_50 (any OpenCV ArUco dictionary) or apriltag:36h11 — what "
        "`vitagloc detect --family` reads (default: %(default)s)",
    )
    p.add_argument(
        "--size",
        type=TAG_SIZE,
        default=0.15,
        metavar="S",
        help="outer side of the black border: 0.15 (metres), 15cm or 150mm; the quiet zone "
        "comes on top (default: 0.15 m, which fits A4 and Letter)",
    )
    p.add_argument(
        "--out",
        type=OutputFile(FORMATS),
        default=None,
        metavar="FILE",
        help="output file: .pdf (a sheet), .svg or .png (one marker) (default: a PDF named "
        "after the family and ids, e.g. vitag-7.pdf)",
    )
    p.add_argument(
        "--dpi",
        type=Number(72.0, 2400.0, "dpi"),
        default=300.0,
        metavar="N",
        help=f"PNG resolution (default: %(default)s; at most {marker_print.MAX_RASTER_PX} px a "
        "side)",
    )
    p.add_argument(
        "--page",
        type=PAGE,
        default="auto",
        metavar="|".join(PAGE.words),
        help="PDF paper size, any case; auto takes the smallest of A4, A3, A2 that holds the "
        "marker (default: %(default)s)",
    )
    p.set_defaults(func=run)


def default_out(family: str, ids: list[int]) -> Path:
    """vitag-7.pdf, aruco-DICT_4X4_50-0-11.pdf: the family and the ids."""
    slug = family.replace(":", "-")
    span = f"{ids[0]}" if len(ids) == 1 else f"{ids[0]}-{ids[-1]}"
    return Path(f"{slug}-{span}.pdf")


def run(args: argparse.Namespace) -> int:
    """Validate the request, write the file and say what was written."""
    ids = [i for group in args.ids for i in group]
    out = Path(args.out) if args.out else default_out(args.family, ids)
    kind = out.suffix.lower()
    if kind != ".pdf" and len(ids) != 1:
        raise UserError(f"a {kind} file holds one marker; use a .pdf for {len(ids)} ids")
    if kind != ".pdf" and args.page != "auto":
        raise UserError(f"--page is the paper of a PDF sheet; {out} is {kind}")
    try:
        markers = [marker_print.make_marker(args.family, i, args.size) for i in ids]
        first = markers[0]
        size = f"{args.size * 1000:g} mm border, {first.extent_m * 1000:.4g} mm with quiet zone"
        if kind == ".svg":
            marker_print.write_svg(out, first)
            what = f"{first.label}; {size}"
        elif kind == ".png":
            n = marker_print.write_png(out, first, args.dpi)
            what = f"{first.label}; {size}; {n}×{n} px at {args.dpi:g} dpi"
        else:
            page, pages = marker_print.write_pdf(out, markers, args.page)
            what = f"{len(markers)} marker(s), {size}, {pages} {page} page(s)"
    except ValueError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"cannot write '{out}': {exc.strerror or exc}") from None
    print(f"wrote {out} ({what})")
    if kind == ".pdf":
        print("print it at 100 % (actual size), not fit-to-page; the bar at the foot is 100 mm")
    return 0
