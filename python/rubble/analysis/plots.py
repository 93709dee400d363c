"""Figures for the analysis objects (matplotlib, no pyplot state: safe under any backend).

Every function returns a :class:`matplotlib.figure.Figure` and writes it to ``path`` when given.
Axes carry units.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
from matplotlib.figure import Figure

from .contacts import ContactOrientation, ContactStrengthNetwork
from .fragments import Fragments
from .strength import DruckerPragerFit
from .triaxial import TriaxialTest

__all__ = ["rose_plots", "triaxial_curves", "dp_plane", "lambda_map", "sn_network",
           "cumulative_mass"]


def _save(fig: Figure, path: Optional[str]) -> Figure:
    if path is not None:
        fig.savefig(path, dpi=150, bbox_inches="tight")
    return fig


def rose_plots(orient: ContactOrientation, modes: Sequence[str] = ("all", "slide", "roll", "twist"),
               path: Optional[str] = None) -> Figure:
    """Contact-orientation roses on the x-y, y-z and z-x planes, one curve per mode.

    Each mode is normalised to a probability per bin, so modes with few contacts stay visible;
    the dashed circle is the isotropic value ``1/nbins``.
    """
    fig = Figure(figsize=(11.0, 3.8))
    edges = np.radians(orient.bin_edges_deg)
    width = edges[1] - edges[0]
    for k, plane in enumerate(("xy", "yz", "zx")):
        ax = fig.add_subplot(1, 3, k + 1, projection="polar")
        for m in modes:
            if m not in orient.histograms[plane] or orient.mode_counts.get(m, 0) == 0:
                continue
            d = orient.density(plane, m)
            if m == "all":
                ax.bar(edges[:-1], d, width=width, align="edge", alpha=0.35, label=m)
            else:
                ax.step(np.append(edges[:-1], edges[-1]), np.append(d, d[0]), where="post", label=m)
        th = np.linspace(0, 2 * np.pi, 200)
        ax.plot(th, np.full_like(th, 1.0 / orient.nbins), "k--", lw=0.8)
        ax.set_title(f"{plane[0]}-{plane[1]} plane (angle from {plane[0]})", fontsize=9)
    fig.axes[0].legend(fontsize=7, loc="lower left", bbox_to_anchor=(-0.2, -0.2))
    fig.suptitle(f"contact orientation (fraction per {orient.bin_width_deg:g} deg bin), "
                 f"anisotropy a = {orient.anisotropy:.3f}", fontsize=10)
    return _save(fig, path)


def triaxial_curves(tests: Sequence[TriaxialTest], labels: Sequence[str],
                    path: Optional[str] = None) -> Figure:
    """Deviator, volumetric strain and CN against axial strain (one curve per test)."""
    fig = Figure(figsize=(11.0, 3.6))
    axs = [fig.add_subplot(1, 3, k + 1) for k in range(3)]
    for t, lab in zip(tests, labels):
        c = t.curves
        e1 = 100.0 * c["eps1"]
        axs[0].plot(e1, c["q"] / 1e3, label=lab)
        axs[0].plot([100.0 * t.peak["eps1"]], [t.peak["q"] / 1e3], "kx")
        axs[1].plot(e1, 100.0 * c["eps_v"], label=lab)
        if c["cn"] is not None:
            axs[2].plot(e1, c["cn"], label=lab)
    axs[0].set_ylabel(r"deviator $\sigma_1-\sigma_3$ (kPa)")
    axs[1].set_ylabel(r"volumetric strain $\varepsilon_v$ (%, contraction +)")
    axs[2].set_ylabel("mechanical coordination number (-)")
    for ax in axs:
        ax.set_xlabel(r"axial strain $\varepsilon_1$ (%)")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def dp_plane(fit: DruckerPragerFit, path: Optional[str] = None, ax=None,
             label: Optional[str] = None) -> Figure:
    """Failure points and the fitted Drucker-Prager line in the ``I1``-``sqrt(J2)`` plane."""
    if ax is None:
        fig = Figure(figsize=(5.0, 4.0))
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure
    x, y = fit.points
    xs = np.linspace(0.0, 1.1 * x.max(), 50)
    lo, hi = fit.phi_ci
    txt = (label + ": " if label else "") + (
        f"phi = {fit.phi:.1f} deg [{lo:.1f}, {hi:.1f}], C = {fit.C / 1e3:.2f} kPa "
        f"[{fit.C_ci[0] / 1e3:.2f}, {fit.C_ci[1] / 1e3:.2f}] ({100 * fit.confidence:.0f}% CI)")
    line, = ax.plot(xs / 1e3, (fit.C + fit.s * xs) / 1e3, "-", label=txt)
    ax.plot(x / 1e3, y / 1e3, "o", color=line.get_color())
    ax.set_xlabel(r"$I_1$ (kPa, compression +)")
    ax.set_ylabel(r"$\sqrt{J_2}$ (kPa)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def lambda_map(centroids: np.ndarray, lam: np.ndarray, axes=(0, 2), slab=None,
               path: Optional[str] = None, vmax: float = 1.5) -> Figure:
    """Stress ratio ``lambda`` of RVEs over a cross-section (RVE centroids coloured by lambda).

    Parameters
    ----------
    centroids : ndarray, shape (m, 3)
    lam : ndarray, shape (m,)
    axes : (int, int)
        Plot axes (0, 2 = x-z section).
    slab : (axis, centre, half_width), optional
        Keep RVEs whose centroid is within the slab.
    """
    c = np.asarray(centroids, float)
    lam = np.asarray(lam, float)
    keep = np.ones(len(c), bool)
    if slab is not None:
        keep = np.abs(c[:, slab[0]] - slab[1]) <= slab[2]
    fig = Figure(figsize=(5.0, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    sc = ax.scatter(c[keep, axes[0]], c[keep, axes[1]], c=np.clip(lam[keep], 0, vmax), s=60,
                    cmap="coolwarm", vmin=0.0, vmax=vmax)
    fig.colorbar(sc, ax=ax, label=r"stress ratio $\lambda$ (-), > 1 yields")
    names = "xyz"
    ax.set_xlabel(f"{names[axes[0]]} (m)")
    ax.set_ylabel(f"{names[axes[1]]} (m)")
    ax.set_aspect("equal")
    return _save(fig, path)


def sn_network(net: ContactStrengthNetwork, axes=(0, 2), path: Optional[str] = None,
               cohesion: Optional[float] = None) -> Figure:
    """Contact-strength network in a slab: segments coloured by ``S_N`` (kPa)."""
    from matplotlib.collections import LineCollection

    seg = net.segments[:, :, list(axes)]
    fig = Figure(figsize=(5.5, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    sn = net.sn / 1e3
    lim = max(np.abs(sn).max() if sn.size else 1.0, (cohesion or 0) / 1e3)
    lc = LineCollection(seg, array=sn, cmap="RdBu_r", linewidths=1.2)
    lc.set_clim(-lim, lim)
    ax.add_collection(lc)
    ax.autoscale()
    fig.colorbar(lc, ax=ax, label=r"$S_N$ (kPa, compression +)")
    names = "xyz"
    ax.set_xlabel(f"{names[axes[0]]} (m)")
    ax.set_ylabel(f"{names[axes[1]]} (m)")
    ax.set_aspect("equal")
    return _save(fig, path)


def cumulative_mass(frags: Sequence[Fragments], labels: Sequence[str],
                    path: Optional[str] = None) -> Figure:
    """Cumulative mass distributions ``N(>= M)`` against ``M / M_total``."""
    fig = Figure(figsize=(5.0, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    for f, lab in zip(frags, labels):
        mf, N = f.cumulative_mass_distribution()
        ax.loglog(mf, N, drawstyle="steps-post", label=lab)
    ax.set_xlabel(r"fragment mass $M/M_{tot}$ (-)")
    ax.set_ylabel(r"cumulative number $N(\geq M)$ (-)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)
