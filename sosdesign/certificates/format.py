"""The certificate file format (SPEC section 13): ``NAME.json`` + ``NAME.npz``.

numpy and the standard library only: the light runtime loads certificates
through this module, so it must not (and does not) import cvxpy, sympy or any
solver.

A :class:`Certificate` is the claim of an offline computation together with
every number needed to re-check it without the solver:

``kind``, ``schema_version``
    Which verifier applies (:mod:`sosdesign.certificates.kinds`) and which
    layout of this file.
``model``
    ``name``, ``parameters``, ``recasting``, ``Ts``, ``state``, ``input``...
``claim``
    What is certified: which set, which feedback, which limits, which domain.
``arrays``
    Name -> numeric ndarray (stored in the ``.npz``): Gram matrices, LMI
    factors, PLDI vertices...
``constraints``
    One entry per SOS / LMI constraint: ``name``, ``type`` (``"lmi"`` or
    ``"sos"``), ``recipe`` (the identity it certifies, interpreted by the
    kind's verifier, which *rebuilds* the matrix / polynomial from the model
    and the stored factors), ``arrays`` (role -> stored array name: basis,
    Gram, multipliers, factors) and ``params`` (small JSON data such as a
    vertex index).  Residuals or result polynomials are never stored as the
    thing to check.
``solver``
    ``name``, ``version``, ``status``, ``tolerances``...
``provenance``
    ``job``, ``task``, ``created``, ``package_version``, timings...

JSON layout (keys sorted)::

    {"format": "sosdesign-certificate", "schema_version": 1, "kind": ..., "name": ...,
     "model": {...}, "claim": {...}, "constraints": [...], "solver": {...},
     "provenance": {...}, "arrays": {NAME: {"dtype": "<f8", "shape": [3, 3]}, ...},
     "hashes": {"arrays_sha256": ..., "payload_sha256": ..., "content_sha256": ...}}

Hashes (SHA-256, hex):

``arrays_sha256``
    Over every array: for each name in sorted order, the length-prefixed JSON
    ``[name, dtype.str, shape]`` and the C-order bytes.
``content_sha256``
    Over the canonical JSON of the document without ``hashes`` (sorted keys,
    compact separators, ASCII, length-prefixed), then the same array stream.
    This is *the* content hash of SPEC section 13: it covers all of it,
    provenance included.
``payload_sha256``
    The same without the ``provenance`` block: equal for two runs of the same
    task whatever the machine, time or scheduler (used to test that a Dask run
    and a process-pool run produce identical certificates).

Loading (:func:`load_certificate`) checks, in order: the JSON parses; format
marker and schema version; document structure; the npz opens
(``allow_pickle=False``) and holds exactly the declared arrays with the
declared dtypes and shapes; ``arrays_sha256`` (a mismatch names the ``.npz``);
``content_sha256`` (names the ``.json``); the kind is known; and then, unless
``verify=False``, the kind's rigorous verifier.  Any failure raises
:class:`~sosdesign.errors.CertificateError` naming the file and the failed
check; nothing is returned in its place.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from sosdesign.errors import CertificateError, CheckFailedError
from sosdesign.hashing import arrays_hash, document_hash, plain_json
from sosdesign.hashing import canonical_json as _canonical_bytes

__all__ = [
    "FORMAT",
    "SCHEMA_VERSION",
    "SUPPORTED_SCHEMAS",
    "Certificate",
    "CertificateVerificationError",
    "save_certificate",
    "load_certificate",
    "certificate_paths",
    "certificate_to_bytes",
    "certificate_from_bytes",
    "canonical_json",
    "sha256_json",
    "arrays_hash",
    "thaw",
    "is_certificate_document",
    "sos_constraint_arrays",
]

FORMAT = "sosdesign-certificate"
SCHEMA_VERSION = 1
SUPPORTED_SCHEMAS = (1,)
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,127}$")
_DTYPE_KINDS = "fiub"  # float, signed / unsigned int, bool; never object, str, complex
_TOP_KEYS = {
    "format": str,
    "schema_version": int,
    "kind": str,
    "name": str,
    "model": dict,
    "claim": dict,
    "constraints": list,
    "solver": dict,
    "provenance": dict,
    "arrays": dict,
    "hashes": dict,
}
_CONSTRAINT_KEYS = {"name": str, "type": str, "recipe": str, "arrays": dict, "params": dict}
_CONSTRAINT_TYPES = ("lmi", "sos", "lp", "check")


class CertificateVerificationError(CertificateError, CheckFailedError):
    """The file is intact but its rigorous check failed (the claim is not proved).

    A :class:`~sosdesign.errors.CertificateError` (the certificate is refused)
    and a :class:`~sosdesign.errors.CheckFailedError` (the CLI exits with 1).
    """


# ----------------------------------------------------------------------------------
# JSON normalisation and hashing
# ----------------------------------------------------------------------------------


def sos_constraint_arrays(name: str, part: Mapping) -> tuple[dict, dict]:
    """The arrays of one stored SOS constraint and the references its JSON entry holds.

    ``part`` has ``basis`` and ``gram`` (the constraint's own Gram block),
    ``sos`` (role -> ``(basis, gram)`` of each SOS multiplier) and optionally
    ``free`` (role -> ``(exps, coefs)`` of each free multiplier).  Arrays are
    named ``NAME.basis``, ``NAME.gram``, ``NAME.ROLE.basis``... and the
    references map ``basis``, ``gram``, ``ROLE.basis``... to those names.
    """
    arrays = {f"{name}.basis": part["basis"], f"{name}.gram": part["gram"]}
    refs = {"basis": f"{name}.basis", "gram": f"{name}.gram"}
    for role, (B, S) in part["sos"].items():
        for what, value in (("basis", B), ("gram", S)):
            arrays[f"{name}.{role}.{what}"] = value
            refs[f"{role}.{what}"] = f"{name}.{role}.{what}"
    for role, (E, C) in part.get("free", {}).items():
        for what, value in (("exps", E), ("coefs", C)):
            arrays[f"{name}.{role}.{what}"] = value
            refs[f"{role}.{what}"] = f"{name}.{role}.{what}"
    return arrays, refs


def _plain(obj, where: str):
    """Deep copy into plain JSON types (dict, list, str, int, float, bool, None)."""
    return plain_json(obj, where, CertificateError)


def _freeze(obj):
    if isinstance(obj, dict):
        return MappingProxyType({k: _freeze(v) for k, v in obj.items()})
    if isinstance(obj, list):
        return tuple(_freeze(v) for v in obj)
    return obj


def thaw(obj):
    """Plain (mutable) JSON copy of a frozen certificate field."""
    if isinstance(obj, Mapping):
        return {k: thaw(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [thaw(v) for v in obj]
    return obj


def canonical_json(doc) -> bytes:
    """Canonical JSON bytes: sorted keys, compact separators, ASCII, no NaN."""
    return _canonical_bytes(thaw(doc))


def sha256_json(doc) -> str:
    """SHA-256 (hex) of :func:`canonical_json`."""
    return hashlib.sha256(canonical_json(doc)).hexdigest()


def _doc_hash(body: dict, arrays: Mapping[str, np.ndarray]) -> str:
    return document_hash(thaw(body), arrays)


# ----------------------------------------------------------------------------------
# the dataclass
# ----------------------------------------------------------------------------------


def _check_array(name: str, a, where: str) -> np.ndarray:
    if not isinstance(name, str) or not re.match(r"^[A-Za-z_][A-Za-z0-9_.\-\[\]]*$", name):
        raise CertificateError(f"{where}: invalid array name {name!r}")
    arr = np.array(a, copy=True, order="C")
    if arr.dtype.kind not in _DTYPE_KINDS or arr.dtype.hasobject:
        raise CertificateError(f"{where}: array {name!r} has unsupported dtype {arr.dtype}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise CertificateError(f"{where}: array {name!r} has non-finite entries")
    arr = arr.astype(arr.dtype.newbyteorder("<"), copy=False)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Certificate:
    """A certificate: claim, model, stored factors, constraints, solver, provenance.

    Immutable: JSON fields are deep-frozen (mappings become read-only views,
    lists tuples; use :func:`thaw` for a mutable copy) and arrays are read-only
    little-endian copies.  Two certificates are equal when their
    :attr:`content_sha256` are.

    Attributes
    ----------
    kind : str
        Certificate kind (a key of :mod:`sosdesign.certificates.kinds`).
    name : str
        File stem; letters, digits, ``_ . -``.
    model, claim, solver, provenance : Mapping
        JSON data (see the module docstring).
    arrays : Mapping[str, ndarray]
        Numeric arrays (float, int, uint, bool).
    constraints : tuple of Mapping
        ``{"name", "type", "recipe", "arrays", "params"}`` per constraint.
    schema_version : int
        Layout version (:data:`SCHEMA_VERSION`).
    origin : Path or None
        The JSON file it was loaded from (not part of the content; kinds use
        it to find referenced files in the same store).
    """

    kind: str
    name: str
    model: Mapping
    claim: Mapping
    arrays: Mapping
    constraints: tuple = ()
    solver: Mapping = field(default_factory=dict)
    provenance: Mapping = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION
    origin: Path | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        s = object.__setattr__
        where = f"certificate {self.name!r}"
        if not isinstance(self.kind, str) or not re.match(r"^[a-z][a-z0-9_]*$", self.kind):
            raise CertificateError(f"{where}: invalid kind {self.kind!r}")
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise CertificateError(f"{where}: invalid name (letters, digits, _ . - only)")
        if self.schema_version not in SUPPORTED_SCHEMAS:
            raise CertificateError(f"{where}: unsupported schema version {self.schema_version!r}")
        for fname in ("model", "claim", "solver", "provenance"):
            val = getattr(self, fname)
            if not isinstance(val, Mapping):
                raise CertificateError(f"{where}: {fname} must be a mapping")
            s(self, fname, _freeze(_plain(val, f"{where}.{fname}")))
        cons = []
        for i, c in enumerate(self.constraints):
            c = _plain(c, f"{where}.constraints[{i}]")
            c.setdefault("arrays", {})
            c.setdefault("params", {})
            _check_constraint(c, f"{where}: constraint #{i}")
            cons.append(c)
        names = [c["name"] for c in cons]
        if len(set(names)) != len(names):
            raise CertificateError(f"{where}: duplicate constraint names")
        s(self, "constraints", tuple(_freeze(c) for c in cons))
        if not isinstance(self.arrays, Mapping):
            raise CertificateError(f"{where}: arrays must be a mapping of name -> array")
        arrs = {k: _check_array(k, v, where) for k, v in self.arrays.items()}
        for c in cons:
            for role, aname in c["arrays"].items():
                if aname not in arrs:
                    raise CertificateError(
                        f"{where}: constraint {c['name']!r} refers to missing array {aname!r} "
                        f"(role {role!r})")
        s(self, "arrays", MappingProxyType(dict(sorted(arrs.items()))))
        body = self._body()
        s(self, "_arrays_sha256", arrays_hash(self.arrays))
        s(self, "_content_sha256", _doc_hash(body, self.arrays))
        body.pop("provenance")
        s(self, "_payload_sha256", _doc_hash(body, self.arrays))

    # -- content ------------------------------------------------------------------------
    def _body(self) -> dict:
        return {
            "format": FORMAT,
            "schema_version": self.schema_version,
            "kind": self.kind,
            "name": self.name,
            "model": thaw(self.model),
            "claim": thaw(self.claim),
            "constraints": thaw(self.constraints),
            "solver": thaw(self.solver),
            "provenance": thaw(self.provenance),
            "arrays": {k: {"dtype": a.dtype.str, "shape": list(a.shape)}
                       for k, a in self.arrays.items()},
        }

    @property
    def content_sha256(self) -> str:
        """SHA-256 over everything (JSON without the hashes, then every array)."""
        return self._content_sha256

    @property
    def payload_sha256(self) -> str:
        """Like :attr:`content_sha256` without the ``provenance`` block."""
        return self._payload_sha256

    @property
    def arrays_sha256(self) -> str:
        """SHA-256 over the arrays alone."""
        return self._arrays_sha256

    def document(self) -> dict:
        """The JSON document as stored (with its hashes)."""
        doc = self._body()
        doc["hashes"] = {"arrays_sha256": self.arrays_sha256,
                         "payload_sha256": self.payload_sha256,
                         "content_sha256": self.content_sha256}
        return doc

    def array(self, name: str) -> np.ndarray:
        """A stored array by name (:class:`CertificateError` if absent)."""
        try:
            return self.arrays[name]
        except KeyError:
            raise CertificateError(f"certificate {self.name!r}: no array {name!r}") from None

    def constraint(self, name: str) -> Mapping:
        """A constraint entry by name."""
        for c in self.constraints:
            if c["name"] == name:
                return c
        raise CertificateError(f"certificate {self.name!r}: no constraint {name!r}")

    def replace(self, **changes) -> Certificate:
        """Copy with some fields changed (hashes recomputed)."""
        kw = {f: getattr(self, f) for f in ("kind", "name", "model", "claim", "arrays",
                                               "constraints", "solver", "provenance",
                                               "schema_version")}
        kw.update(changes)
        for k in ("model", "claim", "solver", "provenance"):
            kw[k] = thaw(kw[k])
        kw["constraints"] = thaw(kw["constraints"])
        return Certificate(**kw)

    def __eq__(self, other):
        if not isinstance(other, Certificate):
            return NotImplemented
        return self.content_sha256 == other.content_sha256

    def __hash__(self):
        return hash(self.content_sha256)

    def __repr__(self):
        return (f"Certificate(kind={self.kind!r}, name={self.name!r}, "
                f"arrays={list(self.arrays)}, constraints={len(self.constraints)}, "
                f"sha256={self.content_sha256[:12]}...)")


def _check_constraint(c: dict, where: str) -> None:
    for key, typ in _CONSTRAINT_KEYS.items():
        if key not in c:
            raise CertificateError(f"{where}: missing key {key!r}")
        if not isinstance(c[key], typ):
            raise CertificateError(f"{where}: {key!r} must be a {typ.__name__}")
    extra = set(c) - set(_CONSTRAINT_KEYS)
    if extra:
        raise CertificateError(f"{where}: unknown keys {sorted(extra)}")
    if c["type"] not in _CONSTRAINT_TYPES:
        raise CertificateError(f"{where}: type {c['type']!r} not in {_CONSTRAINT_TYPES}")
    for role, aname in c["arrays"].items():
        if not isinstance(aname, str):
            raise CertificateError(f"{where}: array reference {role!r} must be a name")


# ----------------------------------------------------------------------------------
# files
# ----------------------------------------------------------------------------------


def certificate_paths(path) -> tuple[Path, Path]:
    """``(NAME.json, NAME.npz)`` for a stem, a ``.json`` or a ``.npz`` path."""
    p = Path(path)
    if p.suffix in (".json", ".npz"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".json"), p.with_name(p.name + ".npz")


def _json_text(cert: Certificate) -> str:
    return json.dumps(cert.document(), sort_keys=True, indent=1, ensure_ascii=True,
                      allow_nan=False) + "\n"


def _npz_bytes(cert: Certificate) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in cert.arrays.items()})
    return buf.getvalue()


def certificate_to_bytes(cert: Certificate) -> tuple[str, bytes]:
    """The two files' contents ``(json_text, npz_bytes)`` (e.g. to ship from a worker)."""
    return _json_text(cert), _npz_bytes(cert)


def _atomic_write(path: Path, data: bytes) -> str:
    """Write ``data`` to a temporary file beside ``path``; return the temp name."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return tmp


def write_certificate_files(json_text: str, npz_bytes: bytes, directory, name: str
                            ) -> tuple[Path, Path]:
    """Write prepared file contents as ``DIR/NAME.json`` + ``DIR/NAME.npz``.

    Both go to temporary files first; the npz is renamed into place before the
    JSON, so a reader never sees a new JSON beside an old npz (an old JSON
    beside a new npz fails the array hash and is refused).
    """
    if not _NAME_RE.match(name):
        raise CertificateError(f"certificate name {name!r}: letters, digits, _ . - only")
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    jpath, npath = d / f"{name}.json", d / f"{name}.npz"
    tmps = []
    try:
        tmps.append(_atomic_write(npath, npz_bytes))
        tmps.append(_atomic_write(jpath, json_text.encode("ascii")))
        os.replace(tmps[0], npath)
        os.replace(tmps[1], jpath)
    finally:
        for t in tmps:
            if os.path.exists(t):
                os.unlink(t)
    return jpath, npath


def save_certificate(cert: Certificate, directory) -> tuple[Path, Path]:
    """Write ``cert`` to ``DIR/NAME.json`` and ``DIR/NAME.npz`` (temp names, then rename).

    Returns
    -------
    (Path, Path)
        The JSON and the npz file.
    """
    return write_certificate_files(*certificate_to_bytes(cert), directory, cert.name)


def is_certificate_document(doc) -> bool:
    """True for a parsed JSON object that claims to be a certificate."""
    return isinstance(doc, dict) and doc.get("format") == FORMAT


def _read_json(jpath: Path) -> dict:
    try:
        raw = jpath.read_bytes()
    except FileNotFoundError:
        raise CertificateError(f"{jpath}: file not found") from None
    except OSError as exc:
        raise CertificateError(f"{jpath}: unreadable ({exc.strerror or exc})") from None
    try:
        doc = json.loads(raw.decode("ascii"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CertificateError(f"{jpath}: not valid JSON, truncated or corrupt ({exc})") from None
    return doc


def _check_document(doc, jpath) -> None:
    if not is_certificate_document(doc):
        raise CertificateError(f"{jpath}: schema: not a {FORMAT} file")
    if doc.get("schema_version") not in SUPPORTED_SCHEMAS:
        raise CertificateError(
            f"{jpath}: schema: unsupported schema_version {doc.get('schema_version')!r} "
            f"(supported: {SUPPORTED_SCHEMAS})")
    for key, typ in _TOP_KEYS.items():
        if key not in doc:
            raise CertificateError(f"{jpath}: schema: missing key {key!r}")
        if not isinstance(doc[key], typ) or (typ is int and isinstance(doc[key], bool)):
            raise CertificateError(f"{jpath}: schema: {key!r} must be a {typ.__name__}")
    extra = set(doc) - set(_TOP_KEYS)
    if extra:
        raise CertificateError(f"{jpath}: schema: unknown keys {sorted(extra)}")
    for k in ("arrays_sha256", "payload_sha256", "content_sha256"):
        v = doc["hashes"].get(k)
        if not (isinstance(v, str) and re.fullmatch(r"[0-9a-f]{64}", v)):
            raise CertificateError(f"{jpath}: schema: hashes.{k} missing or malformed")
    for name, spec in doc["arrays"].items():
        if not (isinstance(spec, dict) and isinstance(spec.get("dtype"), str)
                and isinstance(spec.get("shape"), list)
                and all(isinstance(n, int) and n >= 0 for n in spec["shape"])):
            raise CertificateError(f"{jpath}: schema: arrays.{name} needs dtype and shape")


def _read_npz(data, npath: Path, jpath: Path) -> dict:
    try:
        src = io.BytesIO(data) if isinstance(data, (bytes, bytearray)) else data
        with np.load(src, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CertificateError(f"{npath}: array file not found (named by {jpath.name})") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise CertificateError(
            f"{npath}: unreadable array file, truncated or corrupt ({type(exc).__name__}: "
            f"{exc})") from None


def _assemble(doc: dict, arrays: dict, jpath: Path, npath: Path) -> Certificate:
    _check_document(doc, jpath)
    declared = doc["arrays"]
    missing = sorted(set(declared) - set(arrays))
    extra = sorted(set(arrays) - set(declared))
    if missing:
        raise CertificateError(f"{npath}: arrays {missing} declared by {jpath.name} are missing")
    if extra:
        raise CertificateError(f"{npath}: arrays {extra} are not declared by {jpath.name}")
    for name, spec in declared.items():
        a = arrays[name]
        if a.dtype.str != spec["dtype"] or list(a.shape) != spec["shape"]:
            raise CertificateError(
                f"{npath}: array {name!r} is {a.dtype.str}{list(a.shape)}, "
                f"{jpath.name} declares {spec['dtype']}{spec['shape']}")
    got = arrays_hash(arrays)
    if got != doc["hashes"]["arrays_sha256"]:
        raise CertificateError(
            f"{npath}: hash: array content hash mismatch (stored "
            f"{doc['hashes']['arrays_sha256'][:16]}..., computed {got[:16]}...); the arrays "
            f"were modified or do not belong to {jpath.name}")
    body = {k: v for k, v in doc.items() if k != "hashes"}
    got = _doc_hash(body, arrays)
    if got != doc["hashes"]["content_sha256"]:
        raise CertificateError(
            f"{jpath}: hash: content hash mismatch (stored "
            f"{doc['hashes']['content_sha256'][:16]}..., computed {got[:16]}...); "
            f"{jpath.name} was modified")
    try:
        cert = Certificate(
            kind=doc["kind"], name=doc["name"], model=doc["model"], claim=doc["claim"],
            arrays=arrays, constraints=tuple(doc["constraints"]), solver=doc["solver"],
            provenance=doc["provenance"], schema_version=doc["schema_version"], origin=jpath)
    except CertificateError as exc:
        raise CertificateError(f"{jpath}: schema: {exc}") from None
    if cert.content_sha256 != doc["hashes"]["content_sha256"] or \
            cert.payload_sha256 != doc["hashes"]["payload_sha256"]:
        raise CertificateError(f"{jpath}: hash: stored payload/content hashes are inconsistent")
    if cert.name != jpath.stem:
        raise CertificateError(
            f"{jpath}: schema: file name does not match the certificate name {cert.name!r}")
    return cert


def certificate_from_bytes(json_text: str | bytes, npz_bytes: bytes, name: str = "<memory>",
                           *, verify: bool = False) -> Certificate:
    """Rebuild a certificate from :func:`certificate_to_bytes` output (hashes checked)."""
    jpath, npath = Path(f"{name}.json"), Path(f"{name}.npz")
    try:
        raw = json_text.encode("ascii") if isinstance(json_text, str) else json_text
        doc = json.loads(raw.decode("ascii"))
    except (UnicodeError, json.JSONDecodeError) as exc:
        raise CertificateError(f"{jpath}: not valid JSON ({exc})") from None
    cert = _assemble(doc, _read_npz(npz_bytes, npath, jpath), jpath, npath)
    object.__setattr__(cert, "origin", None)
    if verify:
        _run_verifier(cert, jpath)
    return cert


def load_certificate(path, verify: bool = True) -> Certificate:
    """Load ``NAME.json`` + ``NAME.npz``, check hashes and schema, and (by default) verify.

    Parameters
    ----------
    path : str or Path
        The ``.json``, the ``.npz`` or their common stem.
    verify : bool
        Run the kind's rigorous verifier (no solver) and refuse the certificate
        if any of its checks fails.

    Raises
    ------
    CertificateError
        Missing, malformed, truncated, tampered or mismatched files, unknown
        kind (message: file and failed check).
    CertificateVerificationError
        Intact files whose rigorous check fails.
    """
    jpath, npath = certificate_paths(path)
    doc = _read_json(jpath)
    _check_document(doc, jpath)
    arrays = _read_npz(npath, npath, jpath)
    cert = _assemble(doc, arrays, jpath, npath)
    if verify:
        _run_verifier(cert, jpath)
    return cert


def _run_verifier(cert: Certificate, jpath: Path) -> None:
    from .kinds import get_kind

    kind = get_kind(cert.kind, where=str(jpath))
    rows = kind.verify(cert)
    bad = [r for r in rows if r.passed is False]
    if bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        r = bad[0]
        raise CertificateVerificationError(
            f"{jpath}: check {r.check!r} failed: {r.detail or 'not proved'}{more}")
