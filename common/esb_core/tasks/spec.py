"""Declarative descriptions ("specs") of tasks and input limits: checks of their parameters, and the registries
that turn ``{"name": ..., "type": ..., **params}`` into an object.

A type registers itself under its type name when its class is defined (``class PostureTask(Task,
type_name="posture")``) and reads its parameters from its declared fields (esb_core.tasks.fields), errors
carrying the parameter's path (TaskSpecError); so a class defined anywhere, in a module of one's own too,
is usable by name in scenario files, `esb task add` and the controller. Modules named in
``ESB_TASK_MODULES`` (comma-separated, importable: their folder on PYTHONPATH) are imported before the
first look-up of a type, in every process that reads specs (the controller and the `esb` command alike).

Limits of what a spec may hold, checked before it is parsed (a spec comes from a file or the network):
at most MAX_SPEC_BYTES of text, nested at most MAX_SPEC_DEPTH levels, names the stack syntax can parse,
and gains within (0, MAX_GAIN].
"""

from __future__ import annotations

import importlib
import numbers
import os
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Generic, TypeVar

import numpy as np

from esb_core.stack import EMPTY, StackError, parse_stack

MAX_GAIN = 1e6  # largest task gain k and class-K gain gamma accepted: far above the paper's (k_z = 100)
MAX_NAME_LENGTH = 64  # characters of a task or limit name
MAX_SPEC_BYTES = 64 * 1024  # UTF-8 bytes of one spec's text (a request argument, an `esb task add --json`)
MAX_SPEC_DEPTH = 32  # nesting of [ and { in a spec's text (a spec needs 4; json and YAML parsers recurse)
MODULES_ENV = "ESB_TASK_MODULES"
T = TypeVar("T")

_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")


class TaskSpecError(ValueError):
    """A task or limit description that cannot be turned into a task or limit, in one line.

    reason: what is wrong and what to give instead; path: where in the description (keys and list indices,
    ("tasks", 2, "gain")); task: the task's name when known. str() gives
    ``tasks[2].gain (task 'p1'): must be a positive number of at most 1e+06, got -1``."""

    def __init__(self, reason: str, path: Sequence[str | int] = (), task: str | None = None):
        reason = " ".join(str(reason).split())  # one line, whatever the reason quotes
        super().__init__(reason)
        self.reason, self.path, self.task = reason, tuple(path), task

    def at(self, *outer: str | int) -> TaskSpecError:
        """The same error inside outer: TaskSpecError("...", ("gain",)).at("tasks", 2) is at tasks[2].gain."""
        return TaskSpecError(self.reason, (*outer, *self.path), self.task)

    def of(self, task: str) -> TaskSpecError:
        """The same error naming the task (unless it names one already)."""
        return TaskSpecError(self.reason, self.path, self.task or task)

    def __str__(self) -> str:
        where = format_path(self.path)
        if self.task is not None:
            where = f"{where} (task {self.task!r})" if where else f"task {self.task!r}"
        return f"{where}: {self.reason}" if where else self.reason


def format_path(path: Sequence[str | int]) -> str:
    """("tasks", 2, "target", "center") as tasks[2].target.center; a key that is no identifier (it came from
    the spec: "a b", "x\\ny") quoted, as ['a b'], so that the path stays one line."""
    text = ""
    for item in path:
        if isinstance(item, int):
            text += f"[{item}]"
        elif not str(item).isidentifier():
            text += f"[{str(item)!r}]"
        else:
            text += f".{item}" if text else str(item)
    return text


# --- the text of a spec ----------------------------------------------------------------------------
def nesting_depth(text: str) -> int:
    """Deepest nesting of [ and { in JSON (or YAML flow) text, brackets inside double-quoted strings left
    out; computed without recursion, so it is safe on text that would make a parser recurse too deep."""
    brackets = _NOT_BRACKET.sub("", _STRING.sub("", text))
    if not brackets:
        return 0
    codes = np.frombuffer(brackets.encode("ascii"), dtype=np.uint8)
    steps = np.where((codes == ord("[")) | (codes == ord("{")), 1, -1)
    return int(np.cumsum(steps).max())


def check_spec_text(text: str, what: str = "the task description") -> None:
    """Raise TaskSpecError if text is larger than MAX_SPEC_BYTES or nested deeper than MAX_SPEC_DEPTH: to be
    called before the text is parsed (json.loads and yaml.safe_load recurse once per level)."""
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_SPEC_BYTES:
        raise TaskSpecError(f"{what} is {size} bytes, more than the {MAX_SPEC_BYTES} a spec may have")
    depth = nesting_depth(text)
    if depth > MAX_SPEC_DEPTH:
        raise TaskSpecError(
            f"{what} is nested {depth} levels deep ([ and {{), more than the {MAX_SPEC_DEPTH} "
            "a spec may have (a task spec needs 3)"
        )


# --- parameters ----------------------------------------------------------------------------------
# The checks of one value. Each raises a TaskSpecError without a path; the field (esb_core.tasks.fields) or
# the caller adds where the value is. The *_param forms take the parameter's and the task's names.
def is_number(value: Any) -> bool:
    """A real number that is not a boolean (True is an int to Python, never a coordinate or a gain here)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def check_number(value: Any) -> float:
    """A finite real number (not a boolean, not a string) as a float."""
    if not is_number(value):
        raise TaskSpecError(f"must be a number, got {short(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise TaskSpecError(f"is too large, got {short(value)}") from None
    if not np.isfinite(number):
        raise TaskSpecError(f"must be finite, got {short(value)}")
    return number


def check_positive(value: Any, maximum: float = MAX_GAIN) -> float:
    """A number in (0, maximum]: gains (the task gain k, the class-K gain `gain`, paper eq. 7), max ages."""
    problem = f"must be a positive number of at most {maximum:g}, got {short(value)}"
    if not is_number(value):
        raise TaskSpecError(problem)
    try:
        number = float(value)
    except OverflowError:
        raise TaskSpecError(problem) from None
    if not 0.0 < number <= maximum:  # False for NaN too
        raise TaskSpecError(problem)
    return number


def check_integer(value: Any, minimum: int | None = None) -> int:
    """An integer (not a boolean, not a float such as 3.0) of at least minimum."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise TaskSpecError(f"must be an integer, got {short(value)}")
    if minimum is not None and value < minimum:
        raise TaskSpecError(f"must be at least {minimum}, got {short(value)}")
    return int(value)


def check_vector(value: Any, size: int | None = None) -> np.ndarray:
    """A number or a flat list of finite numbers (no booleans, strings or nested lists) as a float array;
    size: the number of entries it must have."""
    if isinstance(value, np.ndarray):
        items = value.reshape(-1).tolist() if value.ndim <= 1 and value.dtype.kind in "iuf" else [value]
    else:
        items = list(value) if isinstance(value, list | tuple) else [value]
    if not items or not all(is_number(x) for x in items):
        raise TaskSpecError(f"must be a list of numbers, got {short(value)}")
    try:
        arr = np.array(items, dtype=float)
    except OverflowError:
        raise TaskSpecError(f"has a number too large, got {short(value)}") from None
    if size is not None and arr.size != size:
        raise TaskSpecError(f"must have {size} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise TaskSpecError(f"must be finite, got {short(value)}")
    return arr


def check_string(value: Any, choices: Sequence[str] = ()) -> str:
    """A non-empty string (a frame name, an axis), one of choices if any are given."""
    if choices and not (isinstance(value, str) and value in choices):
        raise TaskSpecError(f"must be one of {', '.join(choices)}, got {short(value)}")
    if not isinstance(value, str) or not value:
        raise TaskSpecError(f"must be a non-empty string, got {short(value)}")
    return value


def number_param(value: Any, name: str, task: str) -> float:
    """check_number, the error at name of task."""
    return _named(check_number, value, name, task)


def positive_param(value: Any, name: str, task: str, maximum: float = MAX_GAIN) -> float:
    """check_positive, the error at name of task."""
    return _named(lambda v: check_positive(v, maximum), value, name, task)


def vector_param(value: Any, name: str, task: str, size: int | None = None) -> np.ndarray:
    """check_vector, the error at name of task."""
    return _named(lambda v: check_vector(v, size), value, name, task)


def string_param(value: Any, name: str, task: str) -> str:
    """check_string, the error at name of task."""
    return _named(check_string, value, name, task)


def _named(check: Callable[[Any], T], value: Any, name: str, task: str) -> T:
    try:
        return check(value)
    except TaskSpecError as exc:
        raise exc.at(name).of(task) from None


def check_name(name: Any) -> str:
    """A task or limit name: what the stack syntax parses as one task name ("p1 < z3 < v"); "empty" is the
    empty stack's and refused."""
    if not isinstance(name, str) or not name.strip():
        raise TaskSpecError(f"a task needs a non-empty string `name`, got {name!r}")
    if name == EMPTY:
        raise TaskSpecError(f"{EMPTY!r} is reserved for the empty stack; rename the task")
    if len(name) > MAX_NAME_LENGTH:
        raise TaskSpecError(f"task name {name[:MAX_NAME_LENGTH]!r}... is longer than {MAX_NAME_LENGTH} characters")
    try:
        parsed = parse_stack(name).tasks
    except StackError:
        parsed = ()
    if parsed != (name,):
        raise TaskSpecError(
            f"task name {name!r} may use only letters, digits, '_' and '-' "
            '(it must fit the stack syntax, e.g. "p1 < v")'
        )
    return name


# --- registries ------------------------------------------------------------------------------------
_modules_loaded = False


def load_task_modules(modules: str | None = None) -> list[str]:
    """Import the modules (comma-separated; default: $ESB_TASK_MODULES) that define task or limit types of
    one's own; returns their names. TaskSpecError if one cannot be imported. Runs once per process unless
    modules are given."""
    global _modules_loaded
    if modules is None:
        if _modules_loaded:
            return []
        modules = os.environ.get(MODULES_ENV, "")
    names = [m.strip() for m in modules.split(",") if m.strip()]
    for module in names:
        try:
            importlib.import_module(module)
        except Exception as exc:  # an ImportError, or any error raised by the module's own code
            raise TaskSpecError(
                f"{MODULES_ENV}: cannot import {module!r}: {type(exc).__name__}: {exc} (is its folder on PYTHONPATH?)"
            ) from exc
    _modules_loaded = True
    return names


class TypeRegistry(Generic[T]):
    """Types by their type name, and the one way from a spec to an object of one of them.

    A registered class has ``from_spec(name, params)`` (derived from its fields, esb_core.tasks.fields),
    which pops every parameter it uses from params (a copy of the spec without name and type); what is left
    is reported as unknown."""

    def __init__(self, what: str):
        self.what = what  # "task" or "limit", for messages
        self._types: dict[str, type[T]] = {}

    def register(self, type_name: object, cls: type[T]) -> None:
        """Register cls under type_name; TypeError if another class has that name already (the same class
        defined again, a module imported twice, replaces it), or if type_name is not a non-empty string (it
        comes from a class keyword, which nothing checks before)."""
        if not isinstance(type_name, str) or not type_name:
            raise TypeError(f"{cls.__qualname__}: type_name must be a non-empty string")
        old = self._types.get(type_name)
        if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
            raise TypeError(f"{self.what} type {type_name!r} is already defined by {old.__module__}.{old.__qualname__}")
        self._types[type_name] = cls

    def get(self, type_name: Any) -> type[T] | None:
        """The class registered under type_name (after loading $ESB_TASK_MODULES), or None."""
        load_task_modules()
        return self._types.get(type_name) if isinstance(type_name, str) else None

    def names(self) -> list[str]:
        """Every registered type name, in registration order."""
        load_task_modules()
        return list(self._types)

    def build(self, spec: Any) -> T:
        """The object a spec describes; TaskSpecError says what is wrong (unknown type, missing, bad or
        unknown parameter) and where (the parameter's path, the task's name)."""
        if not isinstance(spec, Mapping):
            raise TaskSpecError(f"a {self.what} description must be a mapping, got {type(spec).__name__}")
        params = dict(spec)
        name, type_name = params.pop("name", None), params.pop("type", None)
        if not isinstance(name, str) or not name.strip():
            raise TaskSpecError(f"{self.what} description {short(spec)} needs a `name`")
        check_name(name)
        cls = self.get(type_name)
        if cls is None:
            known = ", ".join(sorted(self.names()))
            raise TaskSpecError(f"unknown type {short(type_name)}; known {self.what} types: {known}", ("type",), name)
        build: Callable[[str, dict], T] = cls.from_spec  # type: ignore[attr-defined]
        try:
            obj = build(name, params)
        except TaskSpecError as exc:
            raise exc.of(name) from None
        except KeyError as exc:  # a from_spec of one's own that reads params[key]
            raise TaskSpecError(f"missing parameter of a {type_name} {self.what}", (str(exc.args[0]),), name) from None
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise TaskSpecError(f"{type_name}: {exc}", (), name) from None
        if params:
            unknown = sorted(map(str, params))
            raise TaskSpecError(
                f"unknown parameter(s) {', '.join(unknown)} of a {type_name} {self.what}"
                + (f"; it takes {', '.join(taken)}" if (taken := parameter_names(cls)) else ""),
                (unknown[0],) if len(unknown) == 1 else (),
                name,
            )
        return obj


def parameter_names(cls: type) -> list[str]:
    """The keys a type's spec may hold besides name and type (its fields' and their alternatives'), if it
    declares them (esb_core.tasks.fields); [] for a type with a from_spec of its own."""
    names = getattr(cls, "parameter_names", None)
    return list(names()) if callable(names) else []


def short(value: Any, limit: int = 200) -> str:
    """repr of a value given in a spec, cut to limit characters (a spec may hold anything)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."
