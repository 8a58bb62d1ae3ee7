"""`labtwin survey`: the laboratory survey / Earth model of a site (paper section 4, Table 1).

Gravity (Table 1 measured value and WGS84 normal gravity, NIMA TR8350.2 eq 4-1/4-3), its
vertical gradient (paper eq (2), mg/m), the deflection of the vertical (EGM2008, section 4) and
the Earth rate in ENU, all from labtwin.earth.survey_report. The default site is Table 1
(48 deg 16'00.3" N, 11 deg 40'07.2" E, 476 m). A site given with --lat/--lon/--height is not
the lab: its measured gravity and deflection are unknown, so gravity falls back to normal
gravity and the deflection is taken as zero (the report says so).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from labtwin import earth
from labtwin.units import DEG

NAME = "survey"
HELP = "gravity, gravity gradient, deflection of the vertical and Earth rate of the lab site"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--lat/--lon (decimal degrees or DMS text, e.g. 48:16:00.3N), --height, --json."""
    parser.add_argument("--lat", metavar="DEG",
                        help="geodetic latitude (deg, north positive; default Table 1)")
    parser.add_argument("--lon", metavar="DEG",
                        help="longitude (deg, east positive; default Table 1)")
    parser.add_argument("--height", metavar="M",
                        help="height above the WGS84 ellipsoid (m; default 476, Table 1)")
    parser.add_argument("--json", action="store_true", help="print one JSON document")


def _angle(flag: str, text: str) -> float:
    """Degrees from a --lat/--lon value: a plain number (also nan/inf, range-checked by Site)
    or DMS text (earth.parse_dms)."""
    try:
        return float(text)
    except ValueError:
        pass
    try:
        return earth.parse_dms(text)
    except ValueError as exc:
        raise ValueError(f"{flag}: {exc}") from None


def site_from_args(args: argparse.Namespace) -> earth.Site:
    """Table 1 site, or the site of --lat/--lon/--height (no measured gravity, no deflection).
    ValueError names the value and its range (earth.Site checks)."""
    if args.lat is None and args.lon is None and args.height is None:
        return earth.Site()
    table1 = earth.Site()
    lat = table1.latitude if args.lat is None else _angle("--lat", args.lat) * DEG
    lon = table1.longitude if args.lon is None else _angle("--lon", args.lon) * DEG
    try:
        height = table1.height if args.height is None else float(args.height)
    except ValueError:
        raise ValueError(f"--height: {args.height!r} is not a number (m)") from None
    return earth.Site(latitude=lat, longitude=lon, height=height, gravity=None, xi=0.0,
                      eta=0.0)


def report(site: earth.Site, table1: bool) -> dict[str, Any]:
    """earth.survey_report plus where the site, measured gravity and deflection come from."""
    doc = earth.survey_report(site)
    doc["site"]["source"] = "Table 1" if table1 else "command line"
    doc["gravity"]["measured_source"] = ("Table 1" if table1
                                         else "unknown for this site: normal gravity used")
    doc["deflection"]["source"] = ("EGM2008 at the lab (section 4)" if table1
                                   else "unknown for this site: assumed zero")
    return doc


def _rows(doc: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(quantity, value, unit) rows of the human-readable table."""
    s, g, d, w = doc["site"], doc["gravity"], doc["deflection"], doc["earth_rate"]
    measured = "-" if g["measured_mps2"] is None else f"{g['measured_mps2']:.5f}"
    e, n, u = w["enu_radps"]
    de, dn, du = w["enu_degph"]
    return [
        ("latitude", f"{s['latitude_deg']:.6f}", "deg"),
        ("longitude", f"{s['longitude_deg']:.6f}", "deg"),
        ("height", f"{s['height_m']:.1f}", "m (ellipsoidal)"),
        ("gravity, measured", measured, "m/s^2"),
        ("gravity, normal (WGS84)", f"{g['normal_mps2']:.5f}", "m/s^2"),
        ("gravity gradient", f"{g['gradient_mg_per_m']:.4e}", "mg/m"),
        ("deflection xi (N-S)", f"{d['xi_arcsec']:.2f}", "arcsec"),
        ("deflection eta (E-W)", f"{d['eta_arcsec']:.2f}", "arcsec"),
        ("Earth rate E", f"{e:.6e} ({de:.3f} deg/h)", "rad/s"),
        ("Earth rate N", f"{n:.6e} ({dn:.3f} deg/h)", "rad/s"),
        ("Earth rate U", f"{u:.6e} ({du:.3f} deg/h)", "rad/s"),
    ]


def print_table(doc: dict[str, Any]) -> None:
    """Short rich table of the survey report on stdout."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"Lab survey ({doc['site']['source']})")
    for column in ("quantity", "value", "unit"):
        table.add_column(column)
    for row in _rows(doc):
        table.add_row(*row)
    Console().print(table)


def main(args: argparse.Namespace) -> int:
    """Print the survey of the chosen site; 2 with one line on stderr for a bad value."""
    try:
        site = site_from_args(args)
    except ValueError as exc:
        print(f"labtwin survey: {exc}", file=sys.stderr)
        return 2
    table1 = args.lat is None and args.lon is None and args.height is None
    doc = report(site, table1)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print_table(doc)
    return 0
