"""``sosdesign inspect CERT --plot OUT.png``: what a certificate claims, as a table and a figure.

Leader regions: slices of ``Xi`` in the position plane (robot centres) for
several headings, the certified footprint and inscribed disc, and the inputs
over the region against their limits.  Torque-model regions: slices of ``Xi``
at rest (``v = ω = 0``) in the plane of robot centres for several headings,
the certified centre disc, and the speed / turn-rate targets and wheel
torques over sampled states of ``Xi`` against their limits.  Terminal sets:
the ellipsoid's projections and the inputs on its boundary against their
bounds.
"""

from __future__ import annotations

import os

import numpy as np

from ..certificates import load_certificate
from ..errors import InputError


def run_inspect(path: str, plot: str | None, trust: bool) -> int:
    cert = load_certificate(path, verify=not trust)
    print(f"{cert.name}: kind {cert.kind}, schema {cert.schema_version}, "
          f"content sha256 {cert.content_sha256[:16]}…")
    for key, value in sorted(cert.claim.items()):
        if isinstance(value, (int, float, str, bool)):
            print(f"  {key:<28} {value}")
    if plot is None:
        return 0
    import matplotlib

    matplotlib.use("Agg")
    if cert.kind == "leader_region":
        fig = _leader_figure(cert)
    elif cert.kind == "torque_region":
        fig = _torque_figure(cert)
    elif cert.kind == "terminal_set":
        fig = _terminal_figure(cert)
    else:
        raise InputError(f"{path}: no figure for certificate kind {cert.kind!r}")
    tmp = plot + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, plot)
    print(f"  figure                       {plot}")
    return 0


def _leader_figure(cert):
    import matplotlib.pyplot as plt

    from ..runtime.regions import region_from_certificate

    region = region_from_certificate(cert)
    xi = np.zeros(2)
    R = region.footprint_radius * 1.15
    g = np.linspace(-R, R, 241)
    X, Y = np.meshgrid(g, g)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    ax = axes[0]
    headings = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    colors = plt.cm.viridis(np.linspace(0, 1, len(headings)))
    samples_u = []
    for th, col in zip(headings, colors):
        states = np.stack([X, Y, np.full_like(X, th)], axis=-1)
        V, u = region.evaluate(states, xi)
        ax.contour(X, Y, V, levels=[region.level], colors=[col], linewidths=1)
        samples_u.append(u[V <= region.level])
    fp = region.footprint_vertices(xi)
    ax.fill(fp[:, 0], fp[:, 1], fill=False, ec="k", ls="--", lw=1.2, label="certified footprint")
    t = np.linspace(0, 2 * np.pi, 200)
    r_in = cert.claim.get("inscribed_radius_centre", 0.0)
    ax.plot(r_in * np.cos(t), r_in * np.sin(t), "r-", lw=1.2, label="inscribed disc (all headings)")
    for th, col in zip(headings, colors):
        ax.plot([], [], color=col, label=f"theta = {np.degrees(th):.0f} deg")
    ax.set_aspect("equal")
    ax.set_xlabel("px - xi_x [m]")
    ax.set_ylabel("py - xi_y [m]")
    ax.set_title(f"{cert.name}: slices of Xi (robot centres)")
    ax.legend(fontsize=7, loc="upper right")
    u = np.concatenate(samples_u)
    _limit_histograms(axes[1:], [("v [m/s]", u[:, 0], region.v_max),
                                 ("omega [rad/s]", u[:, 1], region.omega_max)])
    fig.tight_layout()
    return fig


def _limit_histograms(axes, panels) -> None:
    """One histogram per ``(label, values, limit)`` with the limits ``±limit`` marked."""
    for a, (name, values, lim) in zip(axes, panels):
        a.hist(values, bins=60, color="#7a9cc6")
        for sgn in (-lim, lim):
            a.axvline(sgn, color="#c0392b", lw=1.5)
        a.set_xlabel(name)
        a.set_title(f"{name.rsplit(' [', 1)[0]} over Xi (limit +-{lim:g})")


def _torque_figure(cert):
    import matplotlib.pyplot as plt

    from ..certificates.kinds.torque_region import TorqueParts, sample_ellipsoid

    parts = TorqueParts(cert)
    mdl = parts.model
    P = np.array([[float(x) for x in row] for row in parts.P])
    R = 1.3 * (mdl.length_unit / np.sqrt(np.linalg.eigvalsh(P[:2, :2]).min()) + mdl.d)
    g = np.linspace(-R, R, 241)
    X, Y = np.meshgrid(g, g)
    fig, axes = plt.subplots(1, 4, figsize=(19, 4.8))
    ax = axes[0]
    headings = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    colors = plt.cm.viridis(np.linspace(0, 1, len(headings)))
    for th, col in zip(headings, colors):
        x = np.stack([X, Y, np.zeros_like(X), np.full_like(X, th), np.zeros_like(X)], axis=-1)
        z = mdl.body_state(x)
        W = np.einsum("...i,ij,...j->...", z, P, z)
        ax.contour(X, Y, W, levels=[1.0], colors=[col], linewidths=1)
        ax.plot([], [], color=col, label=f"theta = {np.degrees(th):.0f} deg")
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(parts.rho_c * np.cos(t), parts.rho_c * np.sin(t), "r-", lw=1.2,
            label="centre disc (at rest, all headings)")
    ax.set_aspect("equal")
    ax.set_xlabel("px - xi_x [m]")
    ax.set_ylabel("py - xi_y [m]")
    ax.set_title(f"{cert.name}: slices of Xi at rest")
    ax.legend(fontsize=7, loc="upper right")
    rng = np.random.default_rng(0)
    z = sample_ellipsoid(P, 20_000, rng)
    theta = rng.uniform(-np.pi, np.pi, z.shape[0])
    x = mdl.world_state(z, theta)
    Kv = parts.Kv.to_polynomial().with_vars(("a", "b", "v", "w"))
    Kw = parts.Kw.to_polynomial().with_vars(("a", "b", "v", "w"))
    vss, wplus = mdl.v_max * Kv(z), mdl.omega_max * Kw(z)
    T = mdl.torques(x, vss, wplus)
    panels = [("v_ss [m/s]", vss, mdl.v_max), ("omega+ [rad/s]", wplus, mdl.omega_max),
              ("T_L, T_R [N m]", T.ravel(), mdl.torque_max)]
    _limit_histograms(axes[1:], panels)
    fig.tight_layout()
    return fig


def _terminal_figure(cert):
    import matplotlib.pyplot as plt

    P = np.asarray(cert.arrays["P"], dtype=float)
    K = np.asarray(cert.arrays["K"], dtype=float)
    w, V = np.linalg.eigh(P)
    rng = np.random.default_rng(0)
    d = rng.standard_normal((20_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    boundary = d @ (V / np.sqrt(w)).T  # x^T P x = 1
    u = boundary @ K.T
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    axes[0].plot(boundary[:, 0], boundary[:, 1], ".", ms=1, color="#7a9cc6")
    axes[0].set_xlabel("px~ [m]")
    axes[0].set_ylabel("py~ [m]")
    axes[0].set_aspect("equal")
    axes[0].set_title(f"{cert.name}: boundary of Xi_j (projection)")
    axes[1].plot(boundary[:, 0], boundary[:, 2], ".", ms=1, color="#7a9cc6")
    axes[1].set_xlabel("px~ [m]")
    axes[1].set_ylabel("theta~ [rad]")
    axes[1].set_title("projection on (px~, theta~)")
    axes[2].plot(u[:, 0], u[:, 1], ".", ms=1, color="#555")
    axes[2].set_xlabel("v~ = K x~ [m/s]")
    axes[2].set_ylabel("omega~ [rad/s]")
    axes[2].set_title("inputs on the boundary")
    fig.tight_layout()
    return fig
