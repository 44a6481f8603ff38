"""Plain JSON and content hashes shared by the certificate store and the PLDI libraries.

numpy + standard library only (the light runtime loads both kinds of file).

* :func:`plain_json` deep-copies a value into plain JSON types and refuses
  anything else (non-string keys, non-finite numbers, objects) with the
  caller's exception class and the path of the offending value.
* :func:`canonical_json` is the byte string every hash is taken over (sorted
  keys, compact separators, ASCII, no NaN).
* :func:`arrays_hash` / :func:`document_hash` hash arrays by name, dtype,
  shape and bytes, each part length-prefixed so that no two different
  contents give the same byte stream.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping

import numpy as np

__all__ = ["arrays_hash", "canonical_json", "document_hash", "log_json", "plain_json",
           "update_array", "update_arrays"]


def plain_json(obj, where: str, error: type[Exception]):
    """Deep copy into plain JSON types (dict, list, str, int, float, bool, None).

    Tuples become lists and numpy scalars Python numbers.  Anything else raises
    ``error(f"{where}...: ...")`` naming the offending path.
    """
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise error(f"{where}: key {k!r} is not a string")
            out[k] = plain_json(v, f"{where}.{k}", error)
        return out
    if isinstance(obj, (list, tuple)):
        return [plain_json(v, f"{where}[{i}]", error) for i, v in enumerate(obj)]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        if not math.isfinite(f):
            raise error(f"{where}: non-finite number {f} cannot be stored")
        return f
    raise error(f"{where}: value of type {type(obj).__name__} cannot be stored in JSON")


def log_json(obj):
    """A lenient JSON copy for logs and provenance: numpy scalars become Python
    numbers, tuples lists, and non-finite floats ``None`` (a log records what
    happened, e.g. an ``inf`` level of a failed step, instead of refusing it)."""
    if isinstance(obj, dict):
        return {k: log_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [log_json(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(float(obj)) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def canonical_json(doc) -> bytes:
    """Canonical JSON bytes of a plain document: sorted keys, compact, ASCII, no NaN."""
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False).encode("ascii")


def update_array(h, name: str, a: np.ndarray) -> None:
    """Feed one named array into hash ``h``: name, dtype and shape, then its bytes."""
    a = np.ascontiguousarray(a)
    head = json.dumps([name, a.dtype.str, list(a.shape)]).encode("ascii")
    h.update(len(head).to_bytes(8, "little"))
    h.update(head)
    data = a.tobytes()
    h.update(len(data).to_bytes(8, "little"))
    h.update(data)


def update_arrays(h, arrays: Mapping[str, np.ndarray]) -> None:
    """Feed every array (sorted by name) into hash ``h`` (:func:`update_array`)."""
    for name in sorted(arrays):
        update_array(h, name, arrays[name])


def arrays_hash(arrays: Mapping[str, np.ndarray]) -> str:
    """SHA-256 (hex) over every array's name, dtype, shape and bytes (sorted by name)."""
    h = hashlib.sha256()
    update_arrays(h, arrays)
    return h.hexdigest()


def document_hash(body, arrays: Mapping[str, np.ndarray]) -> str:
    """SHA-256 (hex) of a plain JSON body (canonical, length-prefixed) and its arrays."""
    h = hashlib.sha256()
    c = canonical_json(body)
    h.update(len(c).to_bytes(8, "little"))
    h.update(c)
    update_arrays(h, arrays)
    return h.hexdigest()
