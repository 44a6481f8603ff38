"""PLDI vertex libraries: storage, content hash, and the online lookup.

numpy only (no sympy, no scipy): followers import this at run time.

A :class:`PLDIWindow` holds the robust PLDI (1.33) of one window: its
continuous-time vertices ``[A_k, B_k]`` (the vertices of the hull (1.32)) and
their Euler discretisations ``Phi_k = I + Ts A_k``, ``G_k = Ts B_k`` (4.4),
with the heading / speed box on which the inclusion is valid.  A
:class:`VertexLibrary` holds many windows keyed by operating point and
window index, and finds the window to use for a measured ``(theta, v)``.

File format (:func:`save_library` / :func:`load_library`): ``NAME.json``
(structure and metadata) beside ``NAME.npz`` (same stem; arrays, ``np.savez``, loaded
with ``allow_pickle=False``).  The JSON carries a SHA-256 over the canonical
JSON (sorted keys, compact separators, the hash field removed) and every array
(name, dtype, shape, C-order bytes, in name order).  A mismatch raises
:class:`~sosdesign.errors.CertificateError` naming the file.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType

import numpy as np

from sosdesign.errors import CertificateError, InputError
from sosdesign.hashing import document_hash, plain_json

__all__ = [
    "WindowKey",
    "PLDIWindow",
    "VertexLibrary",
    "save_library",
    "load_library",
    "library_hash",
    "discretise",
    "SCHEMA",
    "KIND",
]

SCHEMA = 1
KIND = "pldi-vertex-library"
_ARRAYS = ("operating_points", "A", "B", "Phi", "G")


def discretise(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward-Euler vertices ``Phi_k = I + Ts A_k``, ``G_k = Ts B_k`` (4.4).

    Parameters
    ----------
    A : ndarray, shape (..., n, n)
    B : ndarray, shape (..., n, m)
    Ts : float
        Sampling time [s].
    """
    if not (isinstance(Ts, (int, float)) and math.isfinite(Ts) and Ts > 0):
        raise InputError(f"Ts: sampling time must be a positive number, got {Ts!r}")
    A = np.asarray(A, dtype=float)
    n = A.shape[-1]
    return np.eye(n) + Ts * A, Ts * np.asarray(B, dtype=float)


def _wrap(a):
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True, order=True)
class WindowKey:
    """Key of a window: its operating point (the centre of its box) and its index.

    Attributes
    ----------
    theta : float
        Centre heading of the window's heading interval [rad].
    v : float
        Centre speed of the window's speed interval [m/s].
    window : int
        Window index (leg / sector number) inside the library.
    """

    theta: float
    v: float
    window: int


def _frozen_array(a, dtype=float):
    a = np.array(a, dtype=dtype, copy=True, order="C")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class PLDIWindow:
    """The robust PLDI of one window (1.33), continuous and Euler-discretised (4.4).

    Attributes
    ----------
    key : WindowKey
        Operating point and window index.
    theta_interval, v_interval : tuple of float
        The box ``[theta_lo, theta_hi] x [v_lo, v_hi]`` on which every
        Jacobian ``[A(theta, v), B(theta, v)]`` lies in the convex hull of the
        vertices (headings modulo ``2 pi``).  Keep the predicted heading and
        speed inside it for the inclusion to hold.
    theta_bar, v_bar : float
        Half-widths of (1.29), (1.30) around each operating point.
    operating_points : ndarray, shape (P, 2)
        The pairs ``(theta_hat_w, v_hat_w)`` along the nominal path.
    Ts : float
        Sampling time of the discretisation [s].
    model : str
        Model name.
    params : Mapping[str, float]
        Model parameters.
    state_names, input_names : tuple of str
        Coordinates of ``x~`` and ``u~``.
    A, B : ndarray, shapes (Gamma, n, n), (Gamma, n, m)
        Hull vertices ``Vert{Omega}_k`` (1.32), (1.33).
    Phi, G : ndarray, shapes (Gamma, n, n), (Gamma, n, m)
        ``I + Ts A_k`` and ``Ts B_k`` (4.4).
    meta : Mapping
        JSON-serialisable description (nominal path, enclosure settings).
    """

    key: WindowKey
    theta_interval: tuple
    v_interval: tuple
    theta_bar: float
    v_bar: float
    operating_points: np.ndarray
    Ts: float
    model: str
    params: Mapping
    state_names: tuple
    input_names: tuple
    A: np.ndarray
    B: np.ndarray
    Phi: np.ndarray
    G: np.ndarray
    meta: Mapping = field(default_factory=dict)

    def __post_init__(self):
        s = object.__setattr__
        s(self, "theta_interval", tuple(float(x) for x in self.theta_interval))
        s(self, "v_interval", tuple(float(x) for x in self.v_interval))
        s(self, "theta_bar", float(self.theta_bar))
        s(self, "v_bar", float(self.v_bar))
        s(self, "Ts", float(self.Ts))
        s(self, "params", MappingProxyType({str(k): float(v) for k, v in dict(self.params).items()}))
        s(self, "state_names", tuple(str(x) for x in self.state_names))
        s(self, "input_names", tuple(str(x) for x in self.input_names))
        s(self, "meta", MappingProxyType(_jsonable(dict(self.meta))))  # as it will load back
        for name in _ARRAYS:
            s(self, name, _frozen_array(getattr(self, name)))
        n, m = len(self.state_names), len(self.input_names)
        g = self.A.shape[0]
        shapes = {"A": (g, n, n), "B": (g, n, m), "Phi": (g, n, n), "G": (g, n, m)}
        for name, shp in shapes.items():
            if getattr(self, name).shape != shp:
                raise InputError(f"PLDIWindow.{name}: shape {getattr(self, name).shape}, expected {shp}")
        if self.operating_points.ndim != 2 or self.operating_points.shape[1] != 2:
            raise InputError("PLDIWindow.operating_points: expected shape (P, 2)")
        lo, hi = self.theta_interval
        vlo, vhi = self.v_interval
        if not (lo <= hi and vlo <= vhi):
            raise InputError("PLDIWindow: empty heading or speed interval")

    @property
    def n_vertices(self) -> int:
        """``Gamma``, the number of hull vertices."""
        return int(self.A.shape[0])

    @property
    def centre(self) -> tuple[float, float]:
        """Centre ``(theta, v)`` of the window's box."""
        return (0.5 * sum(self.theta_interval), 0.5 * sum(self.v_interval))

    def contains(self, theta, v, tol: float = 0.0) -> np.ndarray:
        """Whether ``(theta, v)`` lies in the window's box (headings modulo ``2 pi``).

        Parameters
        ----------
        theta, v : array_like
            Broadcastable headings [rad] and speeds [m/s].
        tol : float
            Slack added to both half-widths.
        """
        tc, vc = self.centre
        ht = 0.5 * (self.theta_interval[1] - self.theta_interval[0])
        hv = 0.5 * (self.v_interval[1] - self.v_interval[0])
        dth = np.abs(_wrap(np.asarray(theta, dtype=float) - tc))
        if ht >= np.pi:
            dth = np.zeros_like(dth)
        return (dth <= ht + tol) & (np.abs(np.asarray(v, dtype=float) - vc) <= hv + tol)

    def combine(self, alpha) -> tuple[np.ndarray, np.ndarray]:
        """``(Phi(alpha), G(alpha)) = sum_k alpha_k (Phi_k, G_k)`` (4.6).

        Parameters
        ----------
        alpha : array_like, shape (Gamma,)
            A point of the unit simplex (4.5).
        """
        a = np.asarray(alpha, dtype=float)
        if a.shape != (self.n_vertices,) or np.any(a < -1e-12) or abs(a.sum() - 1) > 1e-9:
            raise InputError(f"alpha: need {self.n_vertices} non-negative weights summing to 1")
        return np.tensordot(a, self.Phi, 1), np.tensordot(a, self.G, 1)

    def predict(self, x_tilde, u_tilde) -> np.ndarray:
        """One-step vertex predictions ``Phi_k x~ + G_k u~`` for every vertex, shape ``(Gamma, n)``."""
        return self.Phi @ np.asarray(x_tilde, dtype=float) + self.G @ np.asarray(u_tilde, dtype=float)

    # -- serialisation -------------------------------------------------------------------
    def _json(self) -> dict:
        return {
            "key": {"theta": self.key.theta, "v": self.key.v, "window": self.key.window},
            "theta_interval": list(self.theta_interval),
            "v_interval": list(self.v_interval),
            "theta_bar": self.theta_bar,
            "v_bar": self.v_bar,
            "Ts": self.Ts,
            "model": self.model,
            "params": dict(self.params),
            "state_names": list(self.state_names),
            "input_names": list(self.input_names),
            "n_vertices": self.n_vertices,
            "meta": _jsonable(dict(self.meta)),
        }

    @classmethod
    def _from_json(cls, d: dict, arrays: dict) -> PLDIWindow:
        k = d["key"]
        return cls(
            key=WindowKey(float(k["theta"]), float(k["v"]), int(k["window"])),
            theta_interval=tuple(d["theta_interval"]),
            v_interval=tuple(d["v_interval"]),
            theta_bar=d["theta_bar"],
            v_bar=d["v_bar"],
            Ts=d["Ts"],
            model=d["model"],
            params=d["params"],
            state_names=tuple(d["state_names"]),
            input_names=tuple(d["input_names"]),
            meta=d.get("meta", {}),
            **arrays,
        )


def _jsonable(obj):
    """Deep-copy ``obj`` into plain JSON types (tuples -> lists); refuse anything else."""
    return plain_json(obj, "meta", InputError)


@dataclass(frozen=True, eq=False)
class VertexLibrary:
    """Many PLDI windows keyed by operating point and window.

    Attributes
    ----------
    windows : tuple of PLDIWindow
        The windows, in key order of construction.
    name : str
        Library name.
    meta : Mapping
        JSON-serialisable description.
    """

    windows: tuple
    name: str = "pldi"
    meta: Mapping = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "windows", tuple(self.windows))
        object.__setattr__(self, "meta", MappingProxyType(_jsonable(dict(self.meta))))
        if not all(isinstance(w, PLDIWindow) for w in self.windows):
            raise InputError("VertexLibrary: windows must be PLDIWindow instances")
        keys = [w.key for w in self.windows]
        if len(set(keys)) != len(keys):
            raise InputError("VertexLibrary: duplicate window keys")
        if not self.windows:
            raise InputError("VertexLibrary: no windows")

    def __len__(self) -> int:
        return len(self.windows)

    def __iter__(self):
        return iter(self.windows)

    @cached_property
    def _by_key(self) -> dict:
        return {w.key: w for w in self.windows}

    @cached_property
    def _boxes(self) -> tuple[np.ndarray, ...]:
        c = np.array([w.centre for w in self.windows])
        ht = np.array([0.5 * (w.theta_interval[1] - w.theta_interval[0]) for w in self.windows])
        hv = np.array([0.5 * (w.v_interval[1] - w.v_interval[0]) for w in self.windows])
        return c[:, 0], c[:, 1], np.maximum(ht, 1e-300), np.maximum(hv, 1e-300)

    def keys(self) -> list[WindowKey]:
        """All keys."""
        return [w.key for w in self.windows]

    def __getitem__(self, key: WindowKey) -> PLDIWindow:
        try:
            return self._by_key[key]
        except KeyError:
            raise KeyError(f"no window with key {key}") from None

    def scores(self, theta: float, v: float) -> np.ndarray:
        """Normalised box distance of ``(theta, v)`` to every window.

        ``max(|theta - theta_c| / half_theta, |v - v_c| / half_v)`` with the
        heading difference wrapped to ``[-pi, pi)``; ``<= 1`` means inside.
        """
        tc, vc, ht, hv = self._boxes
        dth = np.abs(_wrap(float(theta) - tc))
        dth = np.where(ht >= np.pi, 0.0, dth)
        return np.maximum(dth / ht, np.abs(float(v) - vc) / hv)

    def nearest(self, theta: float, v: float, *, require_inside: bool = False) -> PLDIWindow:
        """The window whose box is nearest to ``(theta, v)`` (see :meth:`scores`).

        Parameters
        ----------
        theta, v : float
            Current heading [rad] and speed [m/s].
        require_inside : bool
            Raise :class:`~sosdesign.errors.InputError` if no window's box
            contains the point.
        """
        s = self.scores(theta, v)
        i = int(np.argmin(s))
        if require_inside and s[i] > 1.0 + 1e-12:
            raise InputError(f"no window of library {self.name!r} covers (theta={theta}, v={v})")
        return self.windows[i]


# -- hashing and files ---------------------------------------------------------------------
def _hash(doc: dict, arrays: Mapping[str, np.ndarray]) -> str:
    return document_hash({k: v for k, v in doc.items() if k != "sha256"}, arrays)


def _document(lib: VertexLibrary) -> tuple[dict, dict]:
    arrays = {}
    wins = []
    for i, w in enumerate(lib.windows):
        d = w._json()
        d["arrays"] = {}
        for name in _ARRAYS:
            key = f"w{i:05d}_{name}"
            arrays[key] = getattr(w, name)
            d["arrays"][name] = key
        wins.append(d)
    doc = {
        "kind": KIND,
        "schema": SCHEMA,
        "name": lib.name,
        "meta": _jsonable(dict(lib.meta)),
        "windows": wins,
    }
    return doc, arrays


def library_hash(lib: VertexLibrary) -> str:
    """SHA-256 content hash of a library (as it would be stored)."""
    return _hash(*_document(lib))


def _paths(path) -> tuple[Path, Path]:
    p = Path(path)
    if p.suffix in (".json", ".npz"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".json"), p.with_name(p.name + ".npz")


def save_library(lib: VertexLibrary, path) -> tuple[Path, Path]:
    """Write ``lib`` to ``PATH.json`` and ``PATH.npz`` (temp files, then rename).

    Parameters
    ----------
    lib : VertexLibrary
    path : str or Path
        File stem (a ``.json`` / ``.npz`` suffix is dropped).

    Returns
    -------
    (Path, Path)
        The JSON and the npz file.
    """
    jpath, npath = _paths(path)
    jpath.parent.mkdir(parents=True, exist_ok=True)
    doc, arrays = _document(lib)
    doc["sha256"] = _hash(doc, arrays)
    text = json.dumps(doc, sort_keys=True, indent=1, ensure_ascii=True, allow_nan=False) + "\n"
    tmps = []
    try:
        fd, tn = tempfile.mkstemp(prefix=f".{npath.name}.", suffix=".tmp", dir=npath.parent)
        tmps.append(tn)
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        fd, tj = tempfile.mkstemp(prefix=f".{jpath.name}.", suffix=".tmp", dir=jpath.parent)
        tmps.append(tj)
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tn, npath)
        os.replace(tj, jpath)
    finally:
        for t in tmps:
            if os.path.exists(t):
                os.unlink(t)
    return jpath, npath


def load_library(path) -> VertexLibrary:
    """Load a library written by :func:`save_library` and verify its content hash.

    Parameters
    ----------
    path : str or Path
        The ``.json`` file, the ``.npz`` file or their common stem.

    Raises
    ------
    CertificateError
        Missing, malformed, truncated or tampered files (the message names
        the file and the failed check).
    """
    jpath, npath = _paths(path)
    try:
        doc = json.loads(jpath.read_text(encoding="ascii"))
    except FileNotFoundError:
        raise CertificateError(f"{jpath}: file not found") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CertificateError(f"{jpath}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("kind") != KIND:
        raise CertificateError(f"{jpath}: not a {KIND} file")
    if doc.get("schema") != SCHEMA:
        raise CertificateError(f"{jpath}: unsupported schema {doc.get('schema')!r}")
    stored = doc.get("sha256")
    if not isinstance(stored, str):
        raise CertificateError(f"{jpath}: no content hash")
    try:
        with np.load(npath, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CertificateError(f"{npath}: array file not found (named by {jpath})") from None
    except Exception as exc:  # zipfile / format errors of a truncated or corrupt file
        raise CertificateError(f"{npath}: unreadable array file ({type(exc).__name__}: {exc})") from None
    computed = _hash(doc, arrays)
    if computed != stored:
        raise CertificateError(
            f"{jpath}: content hash mismatch (stored {stored[:16]}..., computed "
            f"{computed[:16]}...; {jpath.name} or {npath.name} was modified)"
        )
    try:
        wins = []
        for d in doc["windows"]:
            arrs = {name: arrays[d["arrays"][name]] for name in _ARRAYS}
            wins.append(PLDIWindow._from_json(d, arrs))
        return VertexLibrary(tuple(wins), name=doc["name"], meta=doc.get("meta", {}))
    except (KeyError, TypeError, ValueError, InputError) as exc:
        raise CertificateError(f"{jpath}: malformed library ({type(exc).__name__}: {exc})") from None
