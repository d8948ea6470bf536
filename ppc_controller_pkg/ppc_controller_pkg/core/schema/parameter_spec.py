"""The parameter schema: one spec type, one value check, one parser for every preset section.

Every parameter a preset file sets (the controller law, the controller node, the simulator,
the scenario) is declared once, as a field of a frozen dataclass that derives from
:class:`ParameterSet`, with one of the helpers :func:`double`, :func:`double_array`,
:func:`integer`, :func:`string`, :func:`string_array` and :func:`boolean`::

    @dataclass(frozen=True)
    class FunnelSettings(ParameterSet):
        rho_inf: float = double(0.01, "Steady-state funnel width [m] ...", minimum=0.0,
                                maximum=1e3)

The helper writes the default into the field and the :class:`ParameterSpec` (name, kind,
range, choices, length, description) into the field's metadata, so each default is
written once and the specs are read from the fields (:meth:`ParameterSet.specs`).

* :meth:`ParameterSpec.parse` is the one type and range check of a value. It is what
  :meth:`ParameterSet.from_parameters` applies to each given value and what
  ``__post_init__`` applies to each field, so constructing a set directly and parsing
  parameters refuse a bad value with the same message (``k_eps=1e+12 must be <= 1e9``).
  Then :meth:`ParameterSet.check_rules` checks the rules that tie fields together.
* :class:`ParameterSection` is one node section of a params file (``ppc_controller``,
  ``ppc_sim``, ``ppc_scenario``): it builds the section's sets and, given an ``unknown``
  callback, ignores the names it does not know with one warning naming them, as a ROS node
  ignores an override it never declares (a ``/**`` section's keys for other nodes, a
  shared file's). The offline loader (``core.preset.load_preset``) and the nodes
  (``ros_parameters.declare_section``) both parse a section with it, so a file that one
  refuses every one refuses, with the same message, prefixed by the section's name, and
  a file that one warns about every one warns about, with the same warning.

Kinds are the ROS parameter types: ``double``, ``double_array``, ``integer``, ``string``,
``string_array``, ``bool``. An integer is taken for a double (``k_eps: 1``); NaN and
infinity are refused; ranges are closed intervals ``[minimum, maximum]``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Generic, Self, TypeVar, cast

from ..errors import ParameterError

KINDS = ("double", "double_array", "integer", "string", "string_array", "bool")
"""The parameter kinds, named as the ROS parameter types."""

_SPEC_KEY = "ppc_parameter_spec"
_T = TypeVar("_T")


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter: its name, default, kind, admissible values and description.

    Attributes:
        name: the parameter name users set (``Kp``, ``M``, ``rate_hz``).
        default: the default as a parameter value (a list for an array kind).
        kind: one of :data:`KINDS`.
        description: what the parameter is and what goes wrong when it is wrong.
        minimum: the smallest admissible value (each entry of an array), or None.
        maximum: the largest admissible value (each entry of an array), or None.
        read_only: set at start-up only (structure: frames, joint names, rates).
        choices: the admissible strings of a ``string`` parameter (empty: any).
        length: the number of entries of an array (None: any number).
        entry: what one array entry is for (``axis``, ``joint``), for the messages.
        field: the Python attribute that holds the value (defaults to ``name``).
    """

    name: str
    default: Any
    kind: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None
    entry: str = ""
    field: str = ""

    def parse(self, value: Any, *, length: int | None = None) -> Any:
        """``value`` checked against this spec and normalised (floats, tuples for arrays).

        Args:
            value: the value as a params file or a ROS parameter gives it.
            length: the number of entries an array must have, when the caller knows it
                (the joint count); default: the spec's ``length``.

        Returns:
            A float, int, str or bool; a tuple of floats or of strings for an array.

        Raises:
            ParameterError: naming the value and the rule it breaks.
        """
        kind = self.kind
        if kind == "double":
            out: Any = _number(self.name, value)
        elif kind == "double_array":
            out = tuple(_number(f"{self.name}[{i}]", v)
                        for i, v in enumerate(self._items(value, "numbers", length)))
            self._check_length(out, length)
        elif kind == "integer":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(f"{self.name}={value!r} must be an integer")
            out = int(value)
        elif kind == "string":
            if not isinstance(value, str):
                raise ParameterError(f"{self.name}={value!r} must be a string")
            out = value
        elif kind == "string_array":
            out = tuple(self._items(value, "names", length))
            for i, item in enumerate(out):
                if not isinstance(item, str) or not item:
                    raise ParameterError(f"{self.name}[{i}]={item!r} must be a non-empty string")
            twice = sorted({item for item in out if out.count(item) > 1})
            if twice:
                raise ParameterError(f"{self.name}={list(out)} names {twice} more than once")
            self._check_length(out, length)
        elif kind == "bool":
            if not isinstance(value, bool):
                raise ParameterError(f"{self.name}={value!r} must be true or false")
            out = value
        else:
            raise ParameterError(f"{self.name}: unknown parameter kind {kind!r}")
        if self.choices and out not in self.choices:
            raise ParameterError(f"{self.name}={out!r} must be one of {list(self.choices)}")
        self._check_range(out)
        return out

    def _items(self, value: Any, what: str, length: int | None) -> tuple[Any, ...]:
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
            count = length if length is not None else self.length
            size = f"{count} " if count is not None else ""
            raise ParameterError(f"{self.name}={value!r} must be a list of {size}{what}")
        return tuple(value)

    def _check_length(self, items: tuple[Any, ...], length: int | None) -> None:
        expected = length if length is not None else self.length
        if expected is not None and len(items) != expected:
            per = f" (one per {self.entry})" if self.entry else ""
            raise ParameterError(
                f"{self.name} has {len(items)} entries, must have {expected}{per}")

    def _check_range(self, value: Any) -> None:
        if self.minimum is None and self.maximum is None:
            return
        array = isinstance(value, tuple)
        for i, v in enumerate(value if array else (value,)):
            label = f"{self.name}[{i}]" if array else self.name
            if self.minimum is not None and v < self.minimum:
                raise ParameterError(f"{label}={v} must be >= {self.minimum}")
            if self.maximum is not None and v > self.maximum:
                raise ParameterError(f"{label}={v} must be <= {self.maximum}")


def _number(name: str, value: Any) -> float:
    """``value`` as a finite float; an integer is taken as a double, NaN and inf refused."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}={value!r} must be a number")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f"{name}={out} must be finite")
    return out


# --- the field helpers ------------------------------------------------------------------
def _parameter(default: _T, kind: str, description: str, *, name: str, minimum: float | None,
               maximum: float | None, read_only: bool, choices: tuple[str, ...] = (),
               length: int | None = None, entry: str = "") -> _T:
    """A dataclass field holding ``default`` whose metadata is its spec (name filled later)."""
    plain = list(default) if isinstance(default, tuple) else default
    spec = ParameterSpec(name=name, default=plain, kind=kind, description=description,
                         minimum=minimum, maximum=maximum, read_only=read_only,
                         choices=choices, length=length, entry=entry)
    field: _T = dataclasses.field(default=default, metadata={_SPEC_KEY: spec})
    return field


def double(default: float, description: str, *, name: str = "", minimum: float | None = None,
           maximum: float | None = None, read_only: bool = False) -> float:
    """A ``double`` parameter field (see :class:`ParameterSpec` for the arguments)."""
    return _parameter(float(default), "double", description, name=name, minimum=minimum,
                      maximum=maximum, read_only=read_only)


def double_array(default: tuple[float, ...], description: str, *, name: str = "",
                 minimum: float | None = None, maximum: float | None = None,
                 read_only: bool = False, length: int | None = None,
                 entry: str = "") -> tuple[float, ...]:
    """A ``double_array`` parameter field (see :class:`ParameterSpec` for the arguments)."""
    return _parameter(tuple(float(v) for v in default), "double_array", description, name=name,
                      minimum=minimum, maximum=maximum, read_only=read_only, length=length,
                      entry=entry)


def integer(default: int, description: str, *, name: str = "", minimum: int | None = None,
            maximum: int | None = None, read_only: bool = False) -> int:
    """An ``integer`` parameter field (see :class:`ParameterSpec` for the arguments)."""
    return _parameter(default, "integer", description, name=name, minimum=minimum,
                      maximum=maximum, read_only=read_only)


def string(default: str, description: str, *, name: str = "", choices: tuple[str, ...] = (),
           read_only: bool = False) -> str:
    """A ``string`` parameter field (see :class:`ParameterSpec` for the arguments)."""
    return _parameter(default, "string", description, name=name, minimum=None, maximum=None,
                      read_only=read_only, choices=choices)


def string_array(default: tuple[str, ...], description: str, *, name: str = "",
                 read_only: bool = False, entry: str = "") -> tuple[str, ...]:
    """A ``string_array`` parameter field: distinct, non-empty names."""
    return _parameter(default, "string_array", description, name=name, minimum=None,
                      maximum=None, read_only=read_only, entry=entry)


def boolean(default: bool, description: str, *, name: str = "", read_only: bool = False) -> bool:
    """A ``bool`` parameter field (see :class:`ParameterSpec` for the arguments)."""
    return _parameter(default, "bool", description, name=name, minimum=None, maximum=None,
                      read_only=read_only)


# --- parameter sets ---------------------------------------------------------------------
_SPECS_OF: dict[type, tuple[ParameterSpec, ...]] = {}


class ParameterSet:
    """Base of a frozen dataclass whose fields are parameters declared with the helpers.

    Constructing one checks every field with its spec, then :meth:`check_rules`; an int for
    a double field is stored as a float and a list for an array field as a tuple.
    """

    def __post_init__(self) -> None:
        """Check and normalise every field with its spec, then the cross-field rules."""
        for spec in self.specs():
            value = getattr(self, spec.field)
            parsed = spec.parse(value)
            if parsed is not value:
                object.__setattr__(self, spec.field, parsed)
        self.check_rules()

    def check_rules(self) -> None:
        """Check the rules that tie several fields together (none by default).

        Raises:
            ParameterError: naming the values and the rule.
        """

    @classmethod
    def specs(cls) -> tuple[ParameterSpec, ...]:
        """The spec of every parameter field, in field order."""
        specs = _SPECS_OF.get(cls)
        if specs is None:
            out = []
            for f in dataclasses.fields(cast(Any, cls)):
                spec = f.metadata.get(_SPEC_KEY)
                if spec is not None:
                    out.append(dataclasses.replace(spec, name=spec.name or f.name, field=f.name))
            specs = _SPECS_OF[cls] = tuple(out)
        return specs

    @classmethod
    def spec(cls, name: str) -> ParameterSpec:
        """The spec of parameter ``name``.

        Raises:
            ParameterError: for a name this set does not have.
        """
        for spec in cls.specs():
            if spec.name == name:
                return spec
        raise ParameterError(unknown_parameter_message([name], [s.name for s in cls.specs()]))

    @classmethod
    def field_name(cls, name: str) -> str:
        """The dataclass field that holds parameter ``name`` (``Kp`` -> ``kp``)."""
        return cls.spec(name).field

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any], *, base: Self | None = None,
                        lengths: Mapping[str, int] | None = None) -> Self:
        """Parse a mapping of parameter names to values on top of ``base`` (or the defaults).

        Args:
            values: parameter name -> value, as a params file or ROS gives them.
            base: the set the values change (default: the defaults); it is not modified.
            lengths: parameter name -> the number of entries its array must have, where the
                caller knows it (the joint count).

        Raises:
            ParameterError: an unknown name, a value its spec refuses or a broken rule.
        """
        changes: dict[str, Any] = {}
        for name, value in values.items():
            spec = cls.spec(name)
            changes[spec.field] = spec.parse(value, length=(lengths or {}).get(name))
        start: Any = base if base is not None else cls()
        out: Self = dataclasses.replace(start, **changes)
        return out

    def to_parameters(self) -> dict[str, Any]:
        """The set as parameter names and plain values (lists for arrays)."""
        out: dict[str, Any] = {}
        for spec in self.specs():
            value = getattr(self, spec.field)
            out[spec.name] = list(value) if isinstance(value, tuple) else value
        return out


def unknown_parameter_message(names: Iterable[str], known: Iterable[str]) -> str:
    """``unknown parameter 'rho_infinity' (did you mean 'rho_inf'?)`` for each of ``names``."""
    known = list(known)
    parts = []
    for name in names:
        close = difflib.get_close_matches(name, known, n=1)
        parts.append(f"{name!r} (did you mean {close[0]!r}?)" if close else repr(name))
    word = "parameter" if len(parts) == 1 else "parameters"
    return f"unknown {word} {', '.join(parts)}"


ROS_NODE_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("use_sim_time", False, "bool",
                  "rclpy's own: the node's clock follows /clock instead of the system clock."),
    ParameterSpec("start_type_description_service", True, "bool",
                  "rclpy's own: the node offers ~/get_type_description."),
)
"""Parameters rclpy declares on every node: a section may set them; nobody declares them."""


@dataclass(frozen=True)
class ParameterSection(Generic[_T]):
    """One node section of a params file (``ppc_controller``, ``ppc_sim``, ``ppc_scenario``).

    Attributes:
        name: the section's name, which is the node's name.
        specs: the parameters of the section (those of each of its sets).
        build: the section's known values (name -> value) -> its parsed sets; raises
            :class:`ParameterError` for a value or a rule it refuses.
    """

    name: str
    specs: tuple[ParameterSpec, ...]
    build: Callable[[dict[str, Any]], _T]

    def parse(self, values: Mapping[str, Any], *, name: str | None = None,
              unknown: Callable[[str], None] | None = None) -> _T:
        """Check every value of the section and build its sets.

        The ROS node parameters of :data:`ROS_NODE_PARAMETERS` are checked by type and not
        passed on. A name the section does not know is refused, or, with ``unknown``,
        ignored: ``unknown`` is called once with the warning that names every ignored name
        (``"ppc_sim: ignoring unknown parameter 'rate_hzz' (did you mean 'rate_hz'?)"``,
        see :meth:`unknown_names`) and the known values are parsed as if it were not there.

        Args:
            values: the section's parameters, name -> value.
            name: the section's name in the messages (default: :attr:`name`).
            unknown: takes the warning about the ignored names (None: they are refused).

        Raises:
            ParameterError: ``"<section>: <what is wrong>"``.
        """
        ros = {spec.name: spec for spec in ROS_NODE_PARAMETERS}
        own = {spec.name for spec in self.specs}
        label = name or self.name
        strange = self.unknown_names(values)
        if strange and unknown is not None:
            unknown(f"{label}: ignoring {unknown_parameter_message(strange, sorted(own))}")
        try:
            if strange and unknown is None:
                raise ParameterError(unknown_parameter_message(strange, sorted(own)))
            for key, value in values.items():
                if key in ros:
                    ros[key].parse(value)
            return self.build({key: value for key, value in values.items() if key in own})
        except ParameterError as exc:
            raise ParameterError(f"{label}: {exc}") from None

    def unknown_names(self, values: Iterable[str]) -> list[str]:
        """The names of ``values`` that are neither the section's nor rclpy's own, in order."""
        ros = {spec.name for spec in ROS_NODE_PARAMETERS}
        own = {spec.name for spec in self.specs}
        return [key for key in values if key not in own and key not in ros]
