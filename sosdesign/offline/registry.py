"""Task kinds of the offline runner: the builders behind ``[[task]] kind = "..."``.

A *task kind* turns one ``[[task]]`` table of a job file into one or more
concrete :class:`TaskSpec` objects and builds each one's artifact (a
:class:`~sosdesign.certificates.Certificate` or a PLDI
:class:`~sosdesign.pldi.library.VertexLibrary`).  Builders may import
anything (sympy, cvxpy, Clarabel); they run in worker processes or on Dask
workers.

The protocol (subclass :class:`TaskKind`)
-----------------------------------------
``kind : str``
    The ``kind = "..."`` of the TOML table.
``version : str``
    Builder version; part of every task's input hash.  Bump it when the
    builder's output changes for the same input, so stored results are rebuilt.
``output : str``
    ``"certificate"`` or ``"pldi_library"``.
``fields : Mapping[str, Field]``
    The table's keys besides ``kind`` and ``name``: type, default (or
    :data:`REQUIRED`, or :data:`OPTIONAL` = may be absent, then ``None``),
    a check (returns an error message or ``None``) and a one-line doc.
    Unknown keys, wrong types and failed checks become one-line
    :class:`~sosdesign.errors.InputError` naming the file, the task and the key.
``validate(params, job, where)``
    Cross-field checks (e.g. a bound against the job's limits); raise
    :class:`~sosdesign.errors.InputError` naming the key.
``dependencies(params) -> list[str]``
    Names of other tasks whose outputs this one needs (default none).
``expand(name, params, job, where) -> list[TaskSpec]``
    One table -> concrete tasks (default: one task named ``name``).
``build(spec, job, deps) -> artifact``
    Run the computation.  ``job`` is a plain :class:`JobContext` (model,
    limits, file), ``deps`` maps dependency names to loaded artifacts.  An
    infeasible problem raises :class:`~sosdesign.errors.InfeasibleError` whose
    message says which constraint failed (no artifact is written); a solver that
    did not converge raises :class:`~sosdesign.errors.SolverError`.

Registration: the runner looks kinds up in :data:`BUILTIN_TASK_KINDS`
(``kind -> "module:attribute"``, imported lazily, also inside workers) and in
kinds added with :func:`register_task_kind` (also by import path, so worker
processes can import them).  ``leader_region`` is pre-registered as
``sosdesign.synthesis.leader:TASK``: creating that module (with a ``TASK``
object) is all it takes to enable it; until then a job using it is refused.
"""

from __future__ import annotations

import difflib
import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from sosdesign.errors import InputError

__all__ = [
    "REQUIRED",
    "OPTIONAL",
    "Field",
    "TaskSpec",
    "JobContext",
    "TaskKind",
    "BUILTIN_TASK_KINDS",
    "register_task_kind",
    "task_kind",
    "task_kind_path",
    "known_task_kinds",
    "positive",
    "nonnegative",
    "in_range",
    "one_of",
    "suggest",
]


class _Marker:
    def __init__(self, name):
        self.name = name

    def __repr__(self):
        return self.name


REQUIRED = _Marker("REQUIRED")
OPTIONAL = _Marker("OPTIONAL")

#: kind -> "module:attribute" of its :class:`TaskKind` object.
BUILTIN_TASK_KINDS: dict[str, str] = {
    "pldi_library": "sosdesign.offline.pldi_task:TASK",
    "terminal_set": "sosdesign.synthesis.terminal:TASK",
    # the leader PI regions (SPEC 6): the builder module is added by the leader synthesis;
    # until it exists, a job using this kind is refused with a clear message
    "leader_region": "sosdesign.synthesis.leader:TASK",
    # the leader region of the 5-state torque model (issue 4, part 2)
    "torque_region": "sosdesign.synthesis.leader_torque:TASK",
}
_EXTRA: dict[str, str] = {}
_CACHE: dict[str, TaskKind] = {}


def suggest(word: str, choices) -> str:
    """`` (did you mean 'x'?)`` or an empty string."""
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


# ----------------------------------------------------------------------------------
# fields and checks
# ----------------------------------------------------------------------------------


def positive(x) -> str | None:
    return None if x > 0 else "must be > 0"


def nonnegative(x) -> str | None:
    return None if x >= 0 else "must be >= 0"


def in_range(lo, hi, *, lo_open=False, hi_open=False) -> Callable[[Any], str | None]:
    def check(x):
        ok_lo = x > lo if lo_open else x >= lo
        ok_hi = x < hi if hi_open else x <= hi
        if ok_lo and ok_hi:
            return None
        return (f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}")
    return check


def one_of(*choices) -> Callable[[Any], str | None]:
    def check(x):
        return None if x in choices else f"must be one of {', '.join(map(repr, choices))}" \
            + suggest(x, choices)
    return check


_TYPE_NAMES = {float: "a number", int: "an integer", str: "a string", bool: "true or false",
               list: "a list", dict: "a table"}


@dataclass(frozen=True)
class Field:
    """One key of a task table.

    Attributes
    ----------
    type : type or tuple of types
        ``float`` accepts TOML integers too (converted); ``int`` refuses floats
        and booleans; ``list`` items are checked against ``item``.
    default : object
        :data:`REQUIRED`, :data:`OPTIONAL` (absent -> ``None``) or a value.
    check : callable, optional
        ``check(value) -> message or None`` (for a list: applied to each item).
    doc : str
        One line for ``--help`` style listings.
    item : type, optional
        Item type of a list.
    """

    type: Any
    default: Any = REQUIRED
    check: Callable | None = None
    doc: str = ""
    item: Any = None

    def convert(self, value, where: str):
        types = self.type if isinstance(self.type, tuple) else (self.type,)
        for t in types:
            ok, v = _coerce(value, t, self.item)
            if ok:
                break
        else:
            want = " or ".join(_TYPE_NAMES.get(t, t.__name__) for t in types)
            if self.item is not None and list in types:
                want += f" (of {_TYPE_NAMES.get(self.item, self.item.__name__)}s)"
            raise InputError(f"{where}: expected {want}, got {_show(value)}")
        if self.check is not None:
            items = v if isinstance(v, list) else [v]
            for it in items:
                msg = self.check(it)
                if msg:
                    raise InputError(f"{where}: {msg}, got {_show(it)}")
        return v


def _show(v) -> str:
    r = repr(v)
    return r if len(r) <= 40 else r[:37] + "..."


def _coerce(value, t, item):
    if t is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False, None
        v = float(value)
        return (math.isfinite(v), v)
    if t is int:
        return (isinstance(value, int) and not isinstance(value, bool), value)
    if t is bool:
        return (isinstance(value, bool), value)
    if t is str:
        return (isinstance(value, str), value)
    if t is list:
        if not isinstance(value, list):
            return False, None
        if item is None:
            return True, list(value)
        out = []
        for x in value:
            ok, v = _coerce(x, item, None)
            if not ok:
                return False, None
            out.append(v)
        return True, out
    if t is dict:
        return (isinstance(value, dict), value)
    return (isinstance(value, t), value)


# ----------------------------------------------------------------------------------
# specs and kinds
# ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class JobContext:
    """What every builder sees of the job (plain data; shipped to workers).

    Attributes
    ----------
    name : str
        Job name.
    file : str
        The job file as given.
    sha256 : str
        Hash of the job file's bytes.
    model : Mapping
        ``{"name": ..., "Ts": ..., "parameters": {...}}`` (validated).
    limits : Mapping
        ``{"v_max": ..., "omega_max": ...}`` (validated).
    """

    name: str
    file: str
    sha256: str
    model: Mapping
    limits: Mapping


@dataclass(frozen=True)
class TaskSpec:
    """One concrete task: produces one artifact named :attr:`name`.

    Attributes
    ----------
    name : str
        Output name (file stem in the store).
    kind : str
        Task kind.
    params : Mapping
        Validated parameters, defaults filled in (JSON data).
    deps : tuple of str
        Names of the tasks whose outputs it needs.
    source : str
        Where it came from (file and table), for messages.
    group : str
        The ``[[task]]`` name it was expanded from.
    """

    name: str
    kind: str
    params: Mapping
    deps: tuple = ()
    source: str = ""
    group: str = ""


class TaskKind:
    """Base class of task kinds (see the module docstring)."""

    kind: str = ""
    version: str = "1"
    output: str = "certificate"
    fields: Mapping = MappingProxyType({})

    def validate(self, params: dict, job: JobContext, where: str) -> None:
        return None

    def dependencies(self, params: Mapping) -> list[str]:
        return []

    def expand(self, name: str, params: dict, job: JobContext, where: str,
               specs: Mapping[str, TaskSpec]) -> list[TaskSpec]:
        """Concrete tasks of one table (``specs``: the tasks defined so far, by group name)."""
        return [TaskSpec(name, self.kind, params, tuple(self.dependencies(params)), where, name)]

    def build(self, spec: TaskSpec, job: JobContext, deps: Mapping[str, Any]):
        raise NotImplementedError

    def parse(self, table: Mapping, where: str) -> dict:
        """Check the keys of a task table against :attr:`fields`; fill defaults."""
        out = {}
        for key, value in table.items():
            if key in ("kind", "name"):
                continue
            f = self.fields.get(key)
            if f is None:
                raise InputError(f"{where}: unknown key {key!r} for kind {self.kind!r}"
                                 f"{suggest(key, self.fields)} (known: "
                                 f"{', '.join(sorted(self.fields))})")
            out[key] = f.convert(value, f"{where}: {key}")
        for key, f in self.fields.items():
            if key in out:
                continue
            if f.default is REQUIRED:
                raise InputError(f"{where}: missing required key {key!r} for kind {self.kind!r}")
            out[key] = None if f.default is OPTIONAL else f.default
        return out


def register_task_kind(kind: str, target: str) -> None:
    """Register a task kind by import path ``"package.module:ATTRIBUTE"``.

    The path (not the object) is what workers receive, so the module must be
    importable in them.
    """
    if not isinstance(target, str) or ":" not in target:
        raise InputError(f"task kind {kind!r}: target must be 'module:attribute', got {target!r}")
    _EXTRA[kind] = target
    _CACHE.pop(kind, None)


def known_task_kinds() -> list[str]:
    return sorted(set(BUILTIN_TASK_KINDS) | set(_EXTRA))


def task_kind_path(kind: str, where: str = "") -> str:
    target = _EXTRA.get(kind) or BUILTIN_TASK_KINDS.get(kind)
    if target is None:
        prefix = f"{where}: " if where else ""
        raise InputError(f"{prefix}kind: unknown task kind {kind!r}{suggest(kind, known_task_kinds())}"
                         f" (known: {', '.join(known_task_kinds())})")
    return target


def load_task_kind(target: str) -> TaskKind:
    mod, _, attr = target.partition(":")
    obj = getattr(importlib.import_module(mod), attr)
    if not isinstance(obj, TaskKind):
        raise TypeError(f"{target} is not a TaskKind")
    return obj


def task_kind_available(kind: str) -> bool:
    """Whether the builder module of a registered kind can be imported."""
    try:
        task_kind(kind)
        return True
    except InputError:
        return False


def task_kind(kind: str, where: str = "") -> TaskKind:
    """The :class:`TaskKind` object of ``kind`` (imported on first use).

    Raises
    ------
    InputError
        Unknown kind, or a registered kind whose builder module does not exist.
    """
    if kind in _CACHE:
        return _CACHE[kind]
    target = task_kind_path(kind, where)
    mod = target.partition(":")[0]
    try:
        obj = load_task_kind(target)
    except ModuleNotFoundError as exc:
        if exc.name is None or not (mod == exc.name or mod.startswith(exc.name + ".")):
            raise
        prefix = f"{where}: " if where else ""
        raise InputError(f"{prefix}kind: task kind {kind!r} is not available: its builder "
                         f"module {mod} does not exist yet") from None
    if obj.kind != kind:
        raise InputError(f"task kind {kind!r}: {task_kind_path(kind)} defines kind {obj.kind!r}")
    _CACHE[kind] = obj
    return obj
