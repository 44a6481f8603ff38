"""PLDI windows as referenced by certificates, and the check of stored PLDI libraries.

numpy + scipy + :mod:`sosdesign.pldi.library` (numpy only) + :mod:`sosdesign.pldi.hull`
(numpy / scipy).  No sympy: the unicycle's Jacobian is written out here in numpy.

* :func:`window_hash` -- SHA-256 of one :class:`~sosdesign.pldi.library.PLDIWindow`
  (its key, boxes, ``Ts``, model, parameters and arrays), so that a
  certificate can name the exact window its vertices came from.
* :func:`load_referenced_library` -- the library file a certificate refers to,
  from the certificate's own directory (hash checked by
  :func:`~sosdesign.pldi.library.load_library`).
* :func:`verify_library_file` -- ``sosdesign verify`` of a stored library:
  content hash, Euler discretisation ``Phi = I + Ts A``, ``G = Ts B`` re-done,
  and (falsification) the true Jacobian at sampled headings / speeds of every
  window's box -- corners included -- lies in the hull of the stored vertices.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from sosdesign.errors import CertificateError, InputError
from sosdesign.hashing import update_array
from sosdesign.pldi.library import PLDIWindow, VertexLibrary, load_library

from .format import canonical_json
from .kinds import CheckRow

__all__ = [
    "window_hash",
    "window_summary",
    "load_referenced_library",
    "find_window",
    "unicycle_jacobian",
    "verify_library_file",
    "is_library_document",
    "LIBRARY_KIND",
]

LIBRARY_KIND = "pldi-vertex-library"
_WINDOW_ARRAYS = ("operating_points", "A", "B", "Phi", "G")


def window_hash(w: PLDIWindow) -> str:
    """SHA-256 over a window's key, boxes, ``Ts``, model, parameters and arrays."""
    doc = {
        "key": [w.key.theta, w.key.v, w.key.window],
        "theta_interval": list(w.theta_interval),
        "v_interval": list(w.v_interval),
        "theta_bar": w.theta_bar,
        "v_bar": w.v_bar,
        "Ts": w.Ts,
        "model": w.model,
        "params": dict(w.params),
        "state_names": list(w.state_names),
        "input_names": list(w.input_names),
    }
    h = hashlib.sha256()
    c = canonical_json(doc)
    h.update(len(c).to_bytes(8, "little"))
    h.update(c)
    for name in _WINDOW_ARRAYS:  # in this order (not sorted): stored hashes depend on it
        update_array(h, name, np.asarray(getattr(w, name), dtype="<f8"))
    return h.hexdigest()


def window_summary(w: PLDIWindow) -> dict:
    """The JSON a certificate stores about a window it uses."""
    return {
        "key": [w.key.theta, w.key.v, w.key.window],
        "sha256": window_hash(w),
        "theta_interval": list(w.theta_interval),
        "v_interval": list(w.v_interval),
        "n_vertices": w.n_vertices,
        "Ts": w.Ts,
    }


def is_library_document(doc) -> bool:
    return isinstance(doc, dict) and doc.get("kind") == LIBRARY_KIND


def load_referenced_library(cert, stem: str) -> VertexLibrary:
    """Load library ``stem`` from the certificate's directory (hash-checked).

    Raises
    ------
    CertificateError
        The certificate has no file of origin, or the library is missing or corrupt.
    """
    if cert.origin is None:
        raise CertificateError(f"certificate {cert.name!r}: not loaded from a file, cannot "
                               f"find the PLDI library {stem!r}")
    if not isinstance(stem, str) or "/" in stem or "\\" in stem or stem.startswith("."):
        raise CertificateError(f"certificate {cert.name!r}: invalid library reference {stem!r}")
    path = Path(cert.origin).parent / stem
    return load_library(path)


def find_window(lib: VertexLibrary, key) -> PLDIWindow:
    theta, v, idx = key
    for w in lib.windows:
        if w.key.window == int(idx) and w.key.theta == float(theta) and w.key.v == float(v):
            return w
    raise CertificateError(f"library {lib.name!r}: no window with key {tuple(key)}")


# ----------------------------------------------------------------------------------
# library files
# ----------------------------------------------------------------------------------


def unicycle_jacobian(theta, v) -> tuple[np.ndarray, np.ndarray]:
    """``A(theta, v)``, ``B(theta)`` of the unicycle (1.13), states (px, py, theta), inputs (v, omega)."""
    th = np.asarray(theta, dtype=float)
    vv = np.asarray(v, dtype=float)
    th, vv = np.broadcast_arrays(th, vv)
    c, s = np.cos(th), np.sin(th)
    A = np.zeros(th.shape + (3, 3))
    A[..., 0, 2] = -vv * s
    A[..., 1, 2] = vv * c
    B = np.zeros(th.shape + (3, 2))
    B[..., 0, 0] = c
    B[..., 1, 0] = s
    B[..., 2, 1] = 1.0
    return A, B


def _box_samples(w: PLDIWindow, n: int, rng) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = w.theta_interval
    vlo, vhi = w.v_interval
    corners_t = np.array([lo, lo, hi, hi, 0.5 * (lo + hi)])
    corners_v = np.array([vlo, vhi, vlo, vhi, 0.5 * (vlo + vhi)])
    m = max(n - corners_t.size, 0)
    t = rng.uniform(lo, hi, m)
    v = rng.uniform(vlo, vhi, m)
    edge = rng.random(m) < 0.25  # a quarter on the box edges
    t[edge] = np.where(rng.random(edge.sum()) < 0.5, lo, hi)
    return np.concatenate([corners_t, t]), np.concatenate([corners_v, v])


def verify_library_file(path, *, falsify: bool = True, n_samples: int = 10_000, rng=None
                        ) -> tuple[str, list[CheckRow]]:
    """Rows for one stored PLDI library: hash, discretisation, containment (sampled).

    Returns
    -------
    (name, rows)

    Raises
    ------
    CertificateError
        From :func:`~sosdesign.pldi.library.load_library` when the files cannot be read
        or fail their content hash (the caller turns that into a failed row).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    lib = load_library(path)
    rows = [CheckRow("hash", True, None, "content hash matches", "integrity")]
    # Euler discretisation (4.4), recomputed with the same floating-point operations
    bad = []
    for w in lib.windows:
        n = w.A.shape[-1]
        if not (np.array_equal(w.Phi, np.eye(n) + w.Ts * w.A) and np.array_equal(w.G, w.Ts * w.B)):
            bad.append(w.key.window)
    rows.append(CheckRow("euler vertices", not bad, None,
                         "Phi = I + Ts A, G = Ts B for every vertex" if not bad else
                         f"windows {bad[:5]} have Phi/G that are not I + Ts A / Ts B",
                         "rigorous"))
    if not falsify:
        return lib.name, rows
    models = {w.model for w in lib.windows}
    if models != {"unicycle"}:
        rows.append(CheckRow("falsify containment", None, None,
                             f"no numpy Jacobian for model(s) {sorted(models)}", "falsification"))
        return lib.name, rows
    from sosdesign.pldi.hull import entry_hull

    per = max(1, math.ceil(n_samples / len(lib.windows)))
    worst, worst_w, total = -math.inf, None, 0
    for w in lib.windows:
        n, m = w.A.shape[-1], w.B.shape[-1]
        flat = np.concatenate([w.A, w.B], axis=-1).reshape(w.n_vertices, -1)
        try:
            hull = entry_hull(flat)
        except InputError as exc:
            rows.append(CheckRow("falsify containment", False, None,
                                 f"window {w.key.window}: {exc}", "falsification"))
            return lib.name, rows
        th, v = _box_samples(w, per, rng)
        A, B = unicycle_jacobian(th, v)
        q = np.concatenate([A, B], axis=-1).reshape(len(th), -1)
        scale = max(1.0, float(np.abs(flat).max()))
        viol = float(hull.violation(q).max()) / scale
        total += len(th)
        if viol > worst:
            worst, worst_w = viol, w.key.window
        if n != 3 or m != 2:  # pragma: no cover - guarded by the model check
            break
    tol = 1e-9
    rows.append(CheckRow(
        "falsify containment", worst <= tol, -worst,
        f"{total} (theta, v) samples incl. box corners; worst hull violation {worst:.2e} "
        f"(window {worst_w}, tolerance {tol:g})", "falsification"))
    return lib.name, rows
