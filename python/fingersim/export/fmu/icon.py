"""The icon of an FMU (``model.png``), generated from the model's interface.

A block drawn like a Modelica block icon: the model's name, a port per
input on the left and per output on the right (at most
:data:`MAX_PORTS` each, the rest counted), and the kind of model
(continuous states, sampled, algebraic). Generic: it reads only the
model's variables.
"""

from __future__ import annotations

import io

__all__ = ["model_icon", "ICON_PIXELS", "MAX_PORTS"]

#: width and height of the icon in pixels
ICON_PIXELS = 200
#: ports drawn per side
MAX_PORTS = 8


def _wrapped(name, width=12):
    """A long CamelCase name on two lines, split at the capital nearest its middle."""
    if len(name) <= width:
        return name
    cuts = [k for k in range(1, len(name)) if name[k].isupper() and not name[k - 1].isupper()]
    if not cuts:
        return name
    k = min(cuts, key=lambda c: abs(c - len(name) / 2))
    return name[:k] + "\n" + name[k:]


def _kind(model):
    if model.discretes:
        return f"sampled, {model.sample_period:g} s"
    if model.states:
        n = len(model.states)
        return f"{n} state{'s' if n > 1 else ''}"
    return "algebraic"


def _ports(ax, n, x, inward, color):
    shown = min(n, MAX_PORTS)
    for k in range(shown):
        y = 0.82 - 0.64 * (k + 0.5) / shown
        d = min(0.05, 0.3 / shown)
        # a triangle pointing to the right: filled for an input, open for an output
        ax.add_patch(_polygon([(x - d, y + d), (x + d, y), (x - d, y - d)], inward, color))
    if n > shown:   # inside the block, below the ports
        ax.text(x + (0.08 if inward else -0.08), 0.14, f"+{n - shown}", ha="center", va="center",
                fontsize=7, color=color)


def _polygon(pts, filled, color):
    # deferred: matplotlib is imported by model_icon
    from matplotlib.patches import Polygon
    return Polygon(pts, closed=True, facecolor=color if filled else "white", edgecolor=color, lw=1.0)


def model_icon(model, fvars) -> bytes:
    """PNG bytes of the icon of ``model`` (:data:`ICON_PIXELS` square; ``fvars`` its FMI variable
    table), the same bytes for the same model."""
    # deferred: matplotlib takes about a second to import; only building an FMU needs it
    from matplotlib.figure import Figure
    from matplotlib.patches import FancyBboxPatch
    fig = Figure(figsize=(2.0, 2.0), dpi=ICON_PIXELS / 2.0)   # no pyplot: no global figure state
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.axis("off")
    ax.add_patch(FancyBboxPatch((0.12, 0.08), 0.76, 0.84, boxstyle="round,pad=0,rounding_size=0.06",
                                facecolor="#e8f0fa", edgecolor="#1f4e8c", lw=2.0))
    name = _wrapped(model.name)
    longest = max(len(line) for line in name.split("\n"))
    size = max(6.0, min(13.0, 110.0 / longest))   # bold glyphs ~0.7 em: fits the box between the ports
    ax.text(0.5, 0.6, name, ha="center", va="center", fontsize=size, fontweight="bold", color="#1f4e8c",
            linespacing=1.1)
    ax.text(0.5, 0.38, _kind(model), ha="center", va="center", fontsize=7.5, color="#333333")
    n_in = sum(v.causality == "input" for v in fvars)
    n_out = sum(v.causality == "output" for v in fvars)
    ax.text(0.5, 0.26, f"{n_in} in / {n_out} out", ha="center", va="center", fontsize=7.5, color="#333333")
    _ports(ax, n_in, 0.12, True, "#1f4e8c")
    _ports(ax, n_out, 0.88, False, "#1f4e8c")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=ICON_PIXELS / 2.0, metadata={"Software": "fingersim"})
    return buf.getvalue()
