"""ROS parameters declared from the core's parameter specs, validated by the core.

Both nodes use this module, so a parameter is declared once, as a field of a core parameter
set (``core/law/controller_config.py`` and ``core/supervision/node_config.py`` for the
controller, ``ppc_sim_pkg/core/sim_config.py`` for the sim; see
``core/schema/parameter_spec.py``), and this adapter only turns each :class:`ParameterSpec` into a
``ParameterDescriptor``:

* ``description`` is the spec's sentence (what goes wrong when the value is wrong), plus the
  allowed choices for strings;
* a ``FloatingPointRange`` / ``IntegerRange`` from the spec's ``minimum``/``maximum`` for
  scalars (rclpy applies it to ``double`` and ``integer`` only; arrays, their length and
  their entries are checked by the core, and ``additional_constraints`` says so);
* ``read_only`` for structure (joint names, frames, the sim's rate and mode).

Start-up. :func:`declare_section` parses the node's parameter overrides (``--params-file``,
``-p``) with the core's :class:`ParameterSection` before declaring anything, so a preset the
offline tools refuse (``load_preset``: ``ppc-check``, ``ppc-simulate``, the demo) the node
refuses too, with the same :class:`ParameterError` message (a value out of its range, a
broken rule of the paper), which ``node_runner`` logs as one fatal line. A key the node does
not have (a ``/**:`` section's key for another node, a typo; rcl hands the node its own
section and ``/**`` only) is ignored with one warning naming every such key, the warning
the offline tools print: ``[WARN] [..] [ppc_controller]: ppc_controller: ignoring unknown
parameters 'bogus_key', 'Kd'``. ``use_sim_time`` and rclpy's other own parameters are known.

Integers for doubles. ``ros2 param set /ppc_controller k_eps 1`` sends an INTEGER. A
pre-set callback turns an integer (or integer array) given for a double (or double array)
parameter into that double before rclpy's type check, so the stored value is a double and
the parameter keeps its static type; an empty array of any type (``ros2 param load`` sends
``[]`` as an empty bool array) is an empty array of the parameter's type. A params file with
``k_eps: 1`` is handled the same way at declaration. NaN and infinity are refused (by the
range for scalars, by the core for all).

One request, one set, whole or not at all. rclpy's ``~/set_parameters`` service applies a
request's parameters one at a time, each validated against the others' current values: a
file that switches T1 to T2 (``transformation``, ``M`` and ``beta`` together) is refused at
its first line, and a file refused as a whole would be applied in part.
:class:`BatchParameterService` answers ``~/set_parameters`` with :func:`set_as_one_set`
instead: the request's declared parameters are validated as one new set against the
current values of the others and taken whole, or nothing changes. A value equal to the
current one is no change, for a read-only parameter too, so a node's own dump loads back;
a read-only parameter given another value refuses the request. A name the node does not
declare is answered ``successful=False`` with ``not a parameter of /ppc_controller:
ignored`` and changes nothing else: neither the set's fate nor its values. (The controller
serves this; the sim node keeps rclpy's services.)

What a user sees with the ROS 2 Jazzy command line (``ros2cli``'s ``ros2param``, read in
its sources and tried by hand):

* ``ros2 param load /ppc_controller FILE`` reads FILE with
  ``parameter_dict_from_yaml_file(FILE, use_wildcard=True)`` and no target node: it sends,
  in one ``set_parameters`` request, the keys of EVERY section of the file (``/**`` first,
  then the node sections in an order that changes from run to run; a key in two sections
  is sent once, with the value of the section read last), prints one line per key with the
  result's reason and exits 0 whatever the node answers.
* A preset on a T1 controller, ``ros2 param load /ppc_controller
  config/paper_t2_1khz.yaml``, prints on stdout ``Set parameter transformation successful``
  for each changed parameter and ``Set parameter rho_0 successful: unchanged`` for each
  unchanged one, and on stderr ``Set parameter rate_hz failed: not a parameter of
  /ppc_controller: ignored`` for each key of the ``ppc_sim`` and ``ppc_scenario`` sections.
* A refused file prints on stderr, for each of the node's keys, ``Set parameter Kp failed:
  refused with the whole request, nothing changed: <why>``, e.g. ``rho_inf=0.3 must be <
  rho_0=0.2 (eq. 8)``, ``with these parameters the current error e_x=-0.00014 m is not
  inside the funnel (-0, 0.01) m at t=... s with 10% of its width to spare ...`` or
  ``base_frame is read-only (set at start-up): 'world' is not its value 'base_link'``.
* ``ros2 param dump /ppc_controller`` lists every declared parameter (``use_sim_time`` and
  the read-only ones included); ``ros2 param load`` of that dump, its keys in any order, is
  taken whole (every line ``successful``, with ``: unchanged`` where it is) or refused
  whole.
* ``ros2 param set /ppc_controller beta 0.1`` is a request of one parameter, validated
  against the others' current values: ``Setting parameter failed: beta=0.1 must be 0 with
  T1 (eq. 14)`` (a request of one has no prefix). ``~/set_parameters_atomically`` answers
  the same in one result, and refuses a request with an undeclared name (it promises every
  parameter or none).

Live changes. :class:`ParameterBridge` registers an on-set callback that checks each
changed value with its spec (``ParameterSpec.parse``, the check of start-up and of the
offline loaders: type, range, entries; not an array's length, which follows the set, e.g.
six gains for a pose task) and hands the whole set of changes to a node-supplied
``apply(changes)`` function; that function validates through the core, lengths included
(e.g. ``ControllerConfig.from_parameters(changes, base=current)``) and raises
:class:`~ppc_controller_pkg.core.errors.PpcError` (or ``ValueError``) to refuse. The callback
then answers ``successful=False`` with the error's message as the reason and logs it;
nothing is changed.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService

from ..core.errors import ParameterError
from ..core.schema.parameter_spec import ParameterSection, ParameterSpec
from .node_log import NodeLog

_TYPES: dict[str, Parameter.Type] = {
    "double": Parameter.Type.DOUBLE,
    "double_array": Parameter.Type.DOUBLE_ARRAY,
    "integer": Parameter.Type.INTEGER,
    "string": Parameter.Type.STRING,
    "string_array": Parameter.Type.STRING_ARRAY,
    "bool": Parameter.Type.BOOL,
}


def descriptor_for(spec: ParameterSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of one spec (description, range, read_only, type)."""
    description = spec.description
    if spec.choices:
        description += f" One of: {', '.join(spec.choices)}."
    descriptor = ParameterDescriptor(
        name=spec.name,
        type=_TYPES[spec.kind].value,
        description=description,
        read_only=spec.read_only,
    )
    if spec.choices:
        descriptor.additional_constraints = f"one of {list(spec.choices)}"
    if spec.kind == "double" and spec.minimum is not None and spec.maximum is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(spec.minimum), to_value=float(spec.maximum), step=0.0)]
    elif spec.kind == "integer" and spec.minimum is not None and spec.maximum is not None:
        descriptor.integer_range = [
            IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
    elif spec.kind in ("double_array", "string_array"):
        rules = []
        if spec.length is not None:
            rules.append(f"{spec.length} entries")
        elif spec.entry:
            rules.append(f"one entry per {spec.entry}")
        if spec.minimum is not None or spec.maximum is not None:
            rules.append(f"each entry in [{spec.minimum}, {spec.maximum}]")
        if spec.kind == "string_array":
            rules.append("distinct, non-empty names")
        if rules:
            descriptor.additional_constraints = f"{', '.join(rules)} (checked by the core)"
    return descriptor


def _default_value(spec: ParameterSpec) -> Any:
    value = spec.default
    if spec.kind == "double":
        return float(value)
    if spec.kind == "double_array":
        return [float(v) for v in value]
    if spec.kind == "string_array":
        return [str(v) for v in value]
    return value


_ARRAYS = (Parameter.Type.BYTE_ARRAY, Parameter.Type.BOOL_ARRAY, Parameter.Type.INTEGER_ARRAY,
           Parameter.Type.DOUBLE_ARRAY, Parameter.Type.STRING_ARRAY)


def coerce_to_type(param: Parameter, type_: Parameter.Type) -> Parameter:
    """``param`` as a parameter of type ``type_`` where only its spelling differs.

    An integer given for a double (``k_eps: 1``) is that double, an integer array given for a
    double array those doubles, and an empty array of any type is an empty array of
    ``type_`` (``ros2 param load`` and ``ros2 param set ... "[]"`` send ``[]`` as an empty
    bool array). Any other parameter is returned unchanged (rclpy's type check then refuses
    a wrong type).
    """
    if type_ == Parameter.Type.DOUBLE and param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if type_ == Parameter.Type.DOUBLE_ARRAY and param.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in param.value])
    if (type_ in (Parameter.Type.DOUBLE_ARRAY, Parameter.Type.STRING_ARRAY)
            and param.type_ in _ARRAYS and param.type_ != type_ and len(param.value) == 0):
        return Parameter(param.name, type_, [])
    return param


def coerce_parameter(param: Parameter, spec: ParameterSpec | None) -> Parameter:
    """``param`` coerced to its spec's type (:func:`coerce_to_type`); unchanged without spec."""
    if spec is None:
        return param
    return coerce_to_type(param, _TYPES[spec.kind])


def _overrides(node: Node, specs: Mapping[str, ParameterSpec]) -> dict[str, Parameter]:
    """The node's parameter overrides, fixed in place for their specs.

    An integer for a double is taken as that double, a typeless empty list
    (``initial_joint_positions: []`` in a params file) as an empty array.
    """
    overrides: dict[str, Parameter] = getattr(node, "_parameter_overrides", {})
    for name, override in list(overrides.items()):
        spec = specs.get(name)
        if spec is None:
            continue
        fixed = coerce_parameter(override, spec)
        if spec.kind in ("double_array", "string_array") and (
                fixed.value is None
                or (isinstance(fixed.value, (list, tuple)) and len(fixed.value) == 0)):
            fixed = Parameter(spec.name, _TYPES[spec.kind], [])
        overrides[name] = fixed
    return overrides


def declare_from_specs(node: Node, specs: Iterable[ParameterSpec], *,
                       checked: bool = False) -> dict[str, Any]:
    """Declare every spec on ``node`` (overrides from ``--params-file``/``-p`` apply).

    Each override is checked with its spec first (``spec.parse``), so a value the core
    refuses is refused here with the core's message, prefixed by the node's name. An integer
    override for a double parameter is taken as that double; an empty list in a params file
    is taken as an empty array. :func:`declare_section` also checks the rules that tie
    parameters together (and ignores, with a warning, names the section does not know).

    ``checked``: the overrides were parsed as a whole section already (:func:`declare_section`,
    whose lengths follow the set, e.g. six gains for a pose task), so they are not checked one
    by one again. An array whose default is empty is declared with its type (rclpy would take
    an empty list for a byte array) and reads as empty while unset.

    Returns:
        The declared values by name, as plain Python values.

    Raises:
        ParameterError: ``"<node>: <what is wrong>"`` for an override its spec refuses.
    """
    by_name = {spec.name: spec for spec in specs}
    overrides = _overrides(node, by_name)
    for name, spec in by_name.items():
        if name in overrides and not checked:
            try:
                spec.parse(plain_value(overrides[name]))
            except ParameterError as exc:
                raise ParameterError(f"{node.get_name()}: {exc}") from None
    values: dict[str, Any] = {}
    for spec in by_name.values():
        default = _default_value(spec)
        if spec.kind in ("double_array", "string_array") and len(default) == 0:
            # rclpy types an empty list as a byte array, an override's and a default's alike:
            # declare with the override's entries, or typed and then set to a typed empty
            # array (an unset parameter has no value in ~/get_parameters, and `ros2 param
            # dump` pairs names with values by position); a read-only one gets its read-only
            # descriptor after that.
            given = plain_value(overrides[spec.name]) if spec.name in overrides else None
            descriptor = descriptor_for(spec)
            if given:
                param = node.declare_parameter(spec.name, given, descriptor, ignore_override=True)
                values[spec.name] = plain_value(param)
                continue
            writable = copy.deepcopy(descriptor)
            writable.read_only = False
            node.declare_parameter(spec.name, _TYPES[spec.kind], writable, ignore_override=True)
            node.set_parameters([Parameter(spec.name, _TYPES[spec.kind], [])])
            node.set_descriptor(spec.name, descriptor)
            values[spec.name] = []
            continue
        param = node.declare_parameter(spec.name, default, descriptor_for(spec))
        values[spec.name] = plain_value(param)
    return values


def declare_section(node: Node, section: ParameterSection[Any]) -> dict[str, Any]:
    """Parse the node's overrides as its params-file section, then declare its parameters.

    The overrides go through ``section.parse`` (each value, the rules that tie values
    together), the parser ``core.preset.load_preset`` applies to the same section of the same
    file, so the node and the offline tools refuse a preset alike. An override that is no
    parameter of the section (a ``/**`` key meant for another node, a typo) is ignored with
    one warning naming every such key, the warning the offline tools print
    (``"ppc_controller: ignoring unknown parameter 'Kd'"``); rclpy keeps it as an override
    that nothing declares.

    Returns:
        The declared values by name, as plain Python values.

    Raises:
        ParameterError: ``"<node>: <what is wrong>"``, nothing declared.
    """
    specs = {spec.name: spec for spec in section.specs}
    overrides = _overrides(node, specs)
    section.parse({name: plain_value(p) for name, p in overrides.items()}, name=node.get_name(),
                  unknown=NodeLog(node).warning)
    return declare_from_specs(node, section.specs, checked=True)


def plain_value(param: Parameter) -> Any:
    """The value of ``param`` as plain Python (lists for arrays)."""
    value = param.value
    if param.type_ in (Parameter.Type.DOUBLE_ARRAY, Parameter.Type.INTEGER_ARRAY,
                       Parameter.Type.STRING_ARRAY, Parameter.Type.BOOL_ARRAY):
        return list(value)
    return value


def changes_of(params: Iterable[Parameter]) -> dict[str, Any]:
    """A parameter list as ``{name: plain value}``."""
    return {p.name: plain_value(p) for p in params}


class BatchParameterService(ParameterService):
    """The node's parameter services, each request taken as one set, whole or not at all.

    Create the node with ``start_parameter_services=False`` and then this service on it.
    ``~/set_parameters`` answers with :func:`set_as_one_set`; ``~/set_parameters_atomically``
    with the same, as one result, and refuses a request with an undeclared name (it promises
    every parameter or none). The other services are rclpy's.
    """

    def _set_parameters_callback(self, request: Any, response: Any) -> Any:
        node = self._get_node()
        params = [Parameter.from_parameter_msg(p) for p in request.parameters]
        response.results = set_as_one_set(node, params)
        return response

    def _set_parameters_atomically_callback(self, request: Any, response: Any) -> Any:
        node = self._get_node()
        params = [Parameter.from_parameter_msg(p) for p in request.parameters]
        undeclared = [p.name for p in params if not node.has_parameter(p.name)]
        if undeclared:
            response.result = SetParametersResult(
                successful=False, reason=f"not parameters of {node.get_fully_qualified_name()}: "
                f"{undeclared}; nothing changed")
            return response
        results = set_as_one_set(node, params)
        refused = [r for r in results if not r.successful]
        response.result = refused[0] if refused else SetParametersResult(successful=True)
        return response


def set_as_one_set(node: Node, params: list[Parameter]) -> list[SetParametersResult]:
    """Take one ``set_parameters`` request as one set, whole or not at all; one result each.

    The request's declared parameters are one set: each is coerced to its declared type
    (:func:`coerce_to_type`); a value equal to the current one is no change, a read-only one
    included (a ``ros2 param dump`` holds them all); the others are set with one
    ``node.set_parameters_atomically`` call, which applies the descriptors and the on-set
    callbacks (the core's validation of the whole new set, :class:`ParameterBridge`). Nothing
    is ever applied in part.

    Results, in the request's order:

    * set taken: each changed parameter ``successful`` (no reason), each unchanged one
      ``successful`` with the reason ``"unchanged"``;
    * set refused (a read-only parameter given another value, a value of the wrong type, a
      name given twice with two values, or the node's validation): each declared parameter
      ``successful=False`` with the reason, prefixed, when the request holds more than one,
      by ``"refused with the whole request, nothing changed: "``;
    * a name the node does not declare (another section of the preset): ``successful=False``
      with the reason ``"not a parameter of /<node>: ignored"``, whatever the set's fate;
      it neither fails nor changes the set.

    Returns:
        One ``SetParametersResult`` per parameter of ``params``.
    """
    ignored = f"not a parameter of {node.get_fully_qualified_name()}: ignored"
    undeclared = [p.name for p in params if not node.has_parameter(p.name)]
    wanted: dict[str, Parameter] = {}
    refusal = ""
    for param in (p for p in params if p.name not in undeclared):
        descriptor = node.describe_parameter(param.name)
        param = coerce_to_type(param, Parameter.Type(descriptor.type))
        if param.name in wanted and not _same(wanted[param.name], param):
            refusal = refusal or (f"{param.name} is given twice: {_shown(wanted[param.name])} "
                                  f"and {_shown(param)}")
        wanted[param.name] = param
    changed: list[Parameter] = []
    for name, param in wanted.items():
        current = node.get_parameter(name)
        if _same(current, param):
            continue
        descriptor = node.describe_parameter(name)
        if descriptor.read_only:
            refusal = refusal or (f"{name} is read-only (set at start-up): {_shown(param)} is "
                                  f"not its value {_shown(current)}")
        elif not descriptor.dynamic_typing and param.type_.value != descriptor.type:
            given = ("given no value" if param.type_ == Parameter.Type.NOT_SET
                     else f"={_shown(param)} is {_kind(param.type_)}")
            refusal = refusal or (f"{name}{given}, must be "
                                  f"{_kind(Parameter.Type(descriptor.type))}")
        changed.append(param)
    if refusal:  # found here, before any callback: logged here
        NodeLog(node).warning(f"parameter request refused: {refusal}")
    elif changed:  # the on-set callback logs its own refusal
        result = node.set_parameters_atomically(changed)
        if not result.successful:
            refusal = result.reason or "refused by the node"
    if refusal and len(wanted) > 1:
        refusal = f"refused with the whole request, nothing changed: {refusal}"
    unchanged = set(wanted) - {p.name for p in changed}
    if undeclared:
        NodeLog(node).info(f"parameter request: ignored {undeclared}, not parameters of this "
                           "node")
    results = []
    for param in params:
        if param.name in undeclared:
            results.append(SetParametersResult(successful=False, reason=ignored))
        elif refusal:
            results.append(SetParametersResult(successful=False, reason=refusal))
        elif param.name in unchanged:
            results.append(SetParametersResult(successful=True, reason="unchanged"))
        else:
            results.append(SetParametersResult(successful=True))
    return results


def _same(a: Parameter, b: Parameter) -> bool:
    """Whether two parameters hold the same value of the same type."""
    return bool(a.type_ == b.type_ and plain_value(a) == plain_value(b))


def _shown(param: Parameter) -> str:
    return repr(plain_value(param))


def _kind(type_: Parameter.Type) -> str:
    word = type_.name.lower().replace("_", " ")
    return f"an {word}" if word[0] in "aeiou" else f"a {word}"


class ParameterBridge:
    """Connects a node's parameter services to the core validation.

    Args:
        node: the node whose parameters are declared from ``specs``.
        specs: every declared spec by name (used to coerce integers to doubles).
        apply: called with ``{name: value}`` of one set request (all names, one call); it
            validates the whole new set through the core and takes it, or raises
            ``ValueError`` (``ParameterError`` is one) whose message is the reason.
    """

    def __init__(self, node: Node, specs: Mapping[str, ParameterSpec],
                 apply: Callable[[dict[str, Any]], None]):
        """Register the pre-set and on-set callbacks on ``node``."""
        self._node = node
        self._log = NodeLog(node)
        self._specs = dict(specs)
        self._apply = apply
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)

    def _pre_set(self, params: list[Parameter]) -> list[Parameter]:
        return [coerce_parameter(p, self._specs.get(p.name)) for p in params]

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        changes = {name: value for name, value in changes_of(params).items()
                   if not self._node.has_parameter(name)
                   or plain_value(self._node.get_parameter(name)) != value}
        if not changes:  # every value equals the current one: nothing to check or log
            return SetParametersResult(successful=True)
        try:
            for name, value in changes.items():  # each value: its spec's type and range;
                spec = self._specs.get(name)      # a length follows the set (the task space:
                if spec is not None:              # 6 gains for a pose), apply() checks it
                    spec.parse(value, length=len(value) if isinstance(value, list) else None)
            self._apply(changes)
        except ValueError as exc:  # ParameterError, GoalRejected are ValueErrors
            return self._refuse(str(exc))
        self._log.info(f"parameters changed: {changes}")
        return SetParametersResult(successful=True)

    def _refuse(self, reason: str) -> SetParametersResult:
        self._log.warning(f"parameter change refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)


__all__ = [
    "BatchParameterService", "ParameterBridge", "ParameterType", "changes_of",
    "coerce_parameter", "coerce_to_type", "declare_from_specs", "declare_section",
    "descriptor_for", "plain_value", "set_as_one_set",
]
