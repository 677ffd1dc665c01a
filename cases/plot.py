"""Drawing a layout to scale (matplotlib, imported only here and only when called)."""

from __future__ import annotations

from pathlib import Path

from .layout import Layout


def plot_layout(layout: Layout, path: str | Path | None = None, ax=None, title: str | None = None):
    """Draw the specimen, its grains (hexagons to scale) and the three pins.

    Returns the matplotlib Axes; writes the figure to ``path`` when given.
    """
    import matplotlib

    if path is not None and ax is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Circle, Rectangle

    sp = layout.specimen
    own = ax is None
    if own:
        width = 10.0
        fig, ax = plt.subplots(figsize=(width, width * (sp.height_mm + 4 * sp.pin_radius_mm) / sp.length_mm + 1.0))
    ax.add_patch(Rectangle((0, 0), sp.length_mm, sp.height_mm, facecolor="#d9d4c7", edgecolor="k", lw=0.8))
    if layout.grains:
        sizes = sorted(layout.sizes_um)
        cmap = plt.get_cmap("Blues")
        colours = {s: cmap(0.45 + 0.5 * (i + 1) / len(sizes)) for i, s in enumerate(sizes)}
        faces = [colours[g.size_um] for g in layout.grains]
        ax.add_collection(PolyCollection(layout.vertices_mm(), facecolors=faces, edgecolors="k", linewidths=0.3))
        for s in sizes[::-1]:
            ax.plot([], [], "h", color=colours[s], mec="k", label=f"{s:g} um x {layout.sizes_um[s]}")
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    if not layout.allow_surface_cut:  # bend specimen: show its pins
        for centre in sp.pin_centres_mm().values():
            ax.add_patch(Circle(centre, sp.pin_radius_mm, facecolor="#888888", edgecolor="k", lw=0.6))
        left, right = sp.support_x_mm
        ax.annotate("", (left, -2.4 * sp.pin_radius_mm), (right, -2.4 * sp.pin_radius_mm),
                    arrowprops=dict(arrowstyle="<->", lw=0.6))
        ax.text(sp.midspan_x_mm, -2.4 * sp.pin_radius_mm - 0.3, f"span {sp.span_mm:g} mm", ha="center", va="top",
                fontsize=8)
    s = layout.summary()
    label = title or (layout.name or layout.spec or "layout")
    ax.set_title(
        f"{label}: {s['count']} grains, {s['concentration_pct']:.1f} % conc., "
        f"L_total {s['l_total_mm']:.1f} mm (hexagon perimeter)", fontsize=9)
    ax.set_aspect("equal")
    pad = 2.6 * sp.pin_radius_mm + 0.8
    ax.set_xlim(-0.5, sp.length_mm + 0.5)
    ax.set_ylim(-pad if not layout.allow_surface_cut else -0.3, sp.height_mm + 2.2 * sp.pin_radius_mm + 0.3)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm); tensile face y = 0")
    if path is not None:
        fig = ax.figure
        fig.tight_layout()
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=150)
        if own:
            plt.close(fig)
    return ax
