"""The one place colours are chosen: each method keeps its colour in every plot and every run,
and the truth is always black."""

from __future__ import annotations

import math

TRUTH = "black"
MARKERS = "0.45"
SHELVES = "0.88"
COLOURS = {
    "fixed-lag": "#1f77b4",
    "isam2": "#2ca02c",
    "batch": "#9467bd",
    "kf": "#ff7f0e",
    "dr": "#d62728",
    "dr encoders": "#8c564b",
    "live": "#17becf",
}
"""Method (or variant) → colour; `dr encoders` is dead reckoning without the IMU, `live` the
fixed-lag pose stream received over Zenoh."""
OTHER = "#7f7f7f"


def colour(name: str) -> str:
    """The colour of a method, or of a fixed-lag row with its lag ("fixed-lag 0.5s": a blue,
    darker for longer lags, the same for the same lag in every plot)."""
    if name in COLOURS:
        return COLOURS[name]
    method, _, rest = name.partition(" ")
    if method == "fixed-lag" and rest.endswith("s"):
        try:
            lag = float(rest[:-1])
        except ValueError:
            return COLOURS["fixed-lag"]
        # 0.25 s → light, 10 s → dark, on a log scale
        f = min(max((math.log10(max(lag, 1e-3)) + 0.6) / 1.6, 0.0), 1.0)
        import matplotlib

        rgba = matplotlib.colormaps["Blues"](0.35 + 0.6 * f)
        return matplotlib.colors.to_hex(rgba)
    return COLOURS.get(method, OTHER)
