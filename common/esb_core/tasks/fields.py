"""Parameters of a task or limit type, declared as typed fields of its class (a dataclass), from which its
spec is read (from_spec: defaults, checks, errors with the parameter's path) and written back (params).

    class PostureTask(Task, type_name="posture"):
        joint: int = param(doc="the joint, 0-based", minimum=0)
        target: float = param(doc="q_d [rad]")
        k: float = param(default=1.0, doc="the task's weight k > 0", positive=True)

A field's type says how its value is read and written: float (a finite number), int (an integer), bool, str
(a non-empty string), np.ndarray (a flat list of finite numbers), Trajectory (a target: a list, a number, or
{type: linear|sine, ...}), Names (a list of non-empty strings: frame or link names); ``X | None`` is optional:
None means not given, and params leaves it out.
param() adds the checks of one value and alternative keys; checks across fields go in __post_init__
(after ``super().__post_init__()``, which checks and converts each field). Constructing the class in
Python runs the same checks as reading a spec. A field declared without param() is a parameter too,
checked by its type alone.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Self, dataclass_transform

import numpy as np

from esb_core.tasks.spec import (
    MAX_GAIN,
    TaskSpecError,
    TypeRegistry,
    check_integer,
    check_number,
    check_positive,
    check_string,
    check_vector,
    short,
)
from esb_core.tasks.trajectory import Trajectory, trajectory_from_value

_KEY = "esb_param"  # the dataclass field's metadata key of its Param
Names = tuple[str, ...]  # a parameter's type for a list of names (a spec's list of strings)
KINDS = (float, int, bool, str, np.ndarray, Trajectory, Names)  # the types a parameter may have (or X | None)
MAX_NAMES = 256  # entries of a Names parameter


@dataclass(frozen=True)
class Param:
    """The checks of one parameter besides its type. positive: in (0, maximum] (for a vector: each entry);
    minimum: an int's least value; size: a vector's or a trajectory's entries; nonzero: a vector of norm
    > 1e-9; choices: a string's allowed values; also: alternative keys, each with the conversion of its
    value (read as the field's type) to the field's units, e.g. {"lower_deg": np.deg2rad}."""

    doc: str = ""
    positive: bool = False
    maximum: float = MAX_GAIN
    minimum: int | None = None
    size: int | None = None
    nonzero: bool = False
    choices: tuple[str, ...] = ()
    also: Mapping[str, Callable[[Any], Any]] = dataclasses.field(default_factory=dict)


def param(
    *,
    default: Any = dataclasses.MISSING,
    doc: str = "",
    positive: bool = False,
    maximum: float = MAX_GAIN,
    minimum: int | None = None,
    size: int | None = None,
    nonzero: bool = False,
    choices: tuple[str, ...] = (),
    also: Mapping[str, Callable[[Any], Any]] | None = None,
    kw_only: bool = True,
) -> Any:
    """A parameter field: its default (none: the spec must give it; a keyword, as type checkers read it)
    and checks (Param). A mutable default (a list, an array) is copied for each object."""
    meta = Param(doc, positive, maximum, minimum, size, nonzero, tuple(choices), dict(also or {}))
    metadata = {_KEY: meta}
    if isinstance(default, list | np.ndarray):
        value = default
        return dataclasses.field(default_factory=lambda: value.copy(), metadata=metadata, kw_only=kw_only)
    return dataclasses.field(default=default, metadata=metadata, kw_only=kw_only)


@dataclass(frozen=True)
class SpecField:
    """One parameter of a type: its key, value type (optional: None allowed), checks and whether a spec
    must give it."""

    name: str
    kind: Any  # one of KINDS
    optional: bool
    param: Param
    required: bool

    def parse(self, value: Any) -> Any:
        """The value read and checked as this field's type; TaskSpecError (without a path) otherwise."""
        if value is None and self.optional:
            return None
        p = self.param
        if self.kind is bool:
            if not isinstance(value, bool | np.bool_):
                raise TaskSpecError(f"must be true or false, got {short(value)}")
            return bool(value)
        if self.kind is float:
            return check_positive(value, p.maximum) if p.positive else check_number(value)
        if self.kind is int:
            return check_integer(value, p.minimum)
        if self.kind is str:
            return check_string(value, p.choices)
        if self.kind == Names:
            items = list(value) if isinstance(value, list | tuple) else None
            if not items or len(items) > MAX_NAMES:
                raise TaskSpecError(f"must be a list of 1 to {MAX_NAMES} names, got {short(value)}")
            return tuple(check_string(item, p.choices) for item in items)
        if self.kind is np.ndarray:
            arr = check_vector(value, p.size)
            if p.positive and not np.all((arr > 0) & (arr <= p.maximum)):
                raise TaskSpecError(
                    f"every entry must be a positive number of at most {p.maximum:g}, got {arr.tolist()}"
                )
            if p.nonzero and np.linalg.norm(arr) < 1e-9:
                raise TaskSpecError("must be a non-zero vector")
            return arr
        return trajectory_from_value(value, p.size)  # KINDS holds no other type

    def dump(self, value: Any) -> Any:
        """The value as a spec holds it (lists and numbers)."""
        if isinstance(value, np.ndarray | tuple):
            return list(value) if isinstance(value, tuple) else value.tolist()
        if isinstance(value, Trajectory):
            return value.to_spec()
        return value

    def describe(self) -> str:
        """The key and its alternatives, with the doc: "lower or lower_deg (q^- [rad])"."""
        keys = " or ".join((self.name, *self.param.also))
        return f"{keys} ({self.param.doc})" if self.param.doc else keys


@dataclass_transform(kw_only_default=True, eq_default=False, field_specifiers=(param, dataclasses.field))
@dataclass(eq=False)
class Declared:
    """A type whose parameters are its dataclass fields (every field but `name`); a subclass defined with
    ``type_name="..."`` registers in `registry` under that name. Each subclass is made a dataclass when it
    is defined: keyword-only fields, identity equality (objects stay hashable). A subclass that defines
    __init__ itself is left as it is and reads its spec in a from_spec of its own."""

    type_name: ClassVar[str]
    registry: ClassVar[TypeRegistry[Any]]  # where a subclass with a type_name registers (the tasks', the limits')
    name: str = dataclasses.field(kw_only=False)

    def __init_subclass__(cls, type_name: str | None = None, **kwargs: Any):
        super().__init_subclass__(**kwargs)
        if "__init__" not in cls.__dict__:
            dataclass(eq=False, kw_only=True)(cls)
        if type_name is not None:
            cls.type_name = type_name
            cls.registry.register(type_name, cls)

    def __post_init__(self) -> None:
        """Every parameter checked and converted to its type (an array, a Trajectory); TaskSpecError with the
        parameter's path otherwise."""
        for f in spec_fields(type(self)):
            try:
                setattr(self, f.name, f.parse(getattr(self, f.name)))
            except TaskSpecError as exc:
                raise exc.at(f.name).of(self.name) from None

    @classmethod
    def from_spec(cls, name: str, params: dict[str, Any]) -> Self:
        """The object a spec describes: params is the spec without name and type; every key used is popped
        (what is left is reported as unknown). Defaults fill what is not given; an alternative key's value
        is read and converted (lower_deg to lower); TaskSpecError says which key is missing or wrong."""
        values: dict[str, Any] = {}
        for f in spec_fields(cls):
            given = [key for key in (f.name, *f.param.also) if key in params]
            if len(given) > 1:
                raise TaskSpecError(f"give {' or '.join(given)}, not both", (given[1],), name)
            if not given:
                if f.required:
                    raise TaskSpecError(f"missing; give {f.describe()}", (f.name,), name)
                continue
            key = given[0]
            value = params.pop(key)
            if key != f.name:
                try:
                    value = f.param.also[key](f.parse(value))
                except TaskSpecError as exc:
                    raise exc.at(key).of(name) from None
            values[f.name] = value
        return cls(name, **values)

    @classmethod
    def parameter_names(cls) -> list[str]:
        """The keys a spec of this type may hold besides name and type ([] for a from_spec of its own)."""
        if cls.from_spec.__func__ is not Declared.from_spec.__func__:  # type: ignore[attr-defined]
            return []
        return [key for f in spec_fields(cls) for key in (f.name, *f.param.also)]

    def params(self) -> dict[str, Any]:
        """The parameters as a spec holds them (lists and numbers; None ones left out): from_spec of them
        (with name and type) gives the same object."""
        out = {}
        for f in spec_fields(type(self)):
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = f.dump(value)
        return out


_FIELDS: dict[type, tuple[SpecField, ...]] = {}


def spec_fields(cls: type) -> tuple[SpecField, ...]:
    """The parameters cls declares, in field order (the base's first); TypeError for a field of a type
    that cannot be read from a spec (see the module docstring)."""
    cached = _FIELDS.get(cls)
    if cached is None:
        cached = _FIELDS[cls] = tuple(_spec_fields(cls))
    return cached


def _spec_fields(cls: type) -> Iterator[SpecField]:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name == "name" or not f.init:
            continue
        kind, optional = _kind(hints[f.name], cls, f.name)
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        yield SpecField(f.name, kind, optional, f.metadata.get(_KEY, Param()), required)


def _kind(hint: Any, cls: type, name: str) -> tuple[type, bool]:
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return _kind(rest[0], cls, name)[0], True
    if hint in KINDS:
        return hint, False
    kinds = ", ".join(getattr(k, "__name__", str(k)) for k in KINDS)
    raise TypeError(f"{cls.__name__}.{name}: a parameter's type must be one of {kinds} or `X | None`, got {hint!r}")
