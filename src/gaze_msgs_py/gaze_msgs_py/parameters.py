"""One parameter schema per node: names, types, units, ranges, descriptions and validation.

A node lists its parameters as `ParameterSpec`s and calls `declare_schema`; from then on rclpy
refuses a value that breaks a spec (at start-up from YAML, and on `ros2 param set`) with a reason
that names the parameter and its allowed range, and the node's own `apply` callback sees only
valid values. The specs are plain data, so tests and the README table read them too.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Union

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from gaze_msgs_py.contract import DEFAULT_NAMESPACE, namespace_name
from gaze_msgs_py.errors import GazeError, ParameterValueError
from gaze_msgs_py.ranges import Range, out_of_range

Value = Union[bool, int, float, str]


class _RosYamlLoader(yaml.SafeLoader):
    """YAML as ROS 2 reads a parameter file: `3e-05` and `1e3` are floats (PyYAML's YAML 1.1 wants a dot)."""


_RosYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def load_yaml(text: str) -> Any:  # noqa: ANN401 - whatever the document holds, as yaml.safe_load gives it
    """A YAML document (safe: plain data only) with numbers typed as rclpy types them in a parameter file."""
    return yaml.load(text, Loader=_RosYamlLoader)  # a SafeLoader: plain data only


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: its default fixes the type (float parameters also accept integers).

    A parameter that sets a field of a core's config takes that field's range from the core's table
    (`ranged`), so the node and the core cannot disagree about what is allowed.
    """

    name: str
    default: Value
    description: str
    unit: str = ""
    minimum: float | None = None  # inclusive
    maximum: float | None = None  # inclusive
    choices: tuple[str, ...] = ()
    read_only: bool = False

    @classmethod
    def ranged(cls, name: str, default: Value, description: str, allowed: Range, *,
               read_only: bool = False) -> ParameterSpec:
        """The spec of a parameter whose range (and unit) is an entry of a core's range table."""
        if allowed.low_open or allowed.high_open:
            raise ValueError(f"{name}: a parameter range is closed (as ROS 2 ranges are), got {allowed}")
        return cls(name, default, description, allowed.unit, allowed.low, allowed.high, read_only=read_only)

    @property
    def range(self) -> Range | None:
        """The allowed range of a number, None when any value of the type is."""
        if self.minimum is None and self.maximum is None:
            return None
        integer = isinstance(self.default, int) and not isinstance(self.default, bool)
        return Range(self.minimum, self.maximum, self.unit, integer=integer)

    def allowed(self) -> str:
        """What is allowed, as the errors and the README tables say it."""
        if self.choices:
            return "one of " + ", ".join(self.choices)
        allowed_range = self.range
        if allowed_range is not None:
            return str(allowed_range)
        return f"any {type(self.default).__name__}"

    def check(self, value: object) -> Value:
        """The value converted to the spec's type, or ParameterValueError naming field, value and range."""
        kind = type(self.default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not kind:
            raise ParameterValueError(
                f"{self.name}: expected a {kind.__name__}, got {value!r} ({type(value).__name__})"
            )
        allowed_range = self.range
        if allowed_range is not None:
            allowed_range.check(self.name, value)
        elif (self.choices and value not in self.choices) or (isinstance(value, float) and not math.isfinite(value)):
            raise out_of_range(self.name, value, self.allowed())
        return value

    def descriptor(self) -> ParameterDescriptor:
        """The rclpy descriptor: description with unit and allowed range, and the range itself."""
        unit = f" [{self.unit}]" if self.unit else ""
        descriptor = ParameterDescriptor(
            name=self.name,
            description=f"{self.description}{unit}; allowed {self.allowed()}",
            read_only=self.read_only,
            dynamic_typing=isinstance(self.default, float),  # so that `1` is accepted for 1.0
        )
        if self.minimum is not None and self.maximum is not None:
            if isinstance(self.default, float):
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(self.minimum), to_value=float(self.maximum), step=0.0)
                ]
            elif isinstance(self.default, int) and not isinstance(self.default, bool):
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.minimum), to_value=int(self.maximum), step=1)
                ]
        return descriptor


def per_joint(joints: Iterable[str], specs: Iterable[ParameterSpec]) -> list[ParameterSpec]:
    """The specs repeated under each joint's prefix (`pan.inertia`, `tilt.inertia`, ...)."""
    specs = list(specs)
    return [replace(spec, name=f"{joint}.{spec.name}") for joint in joints for spec in specs]


def schema_defaults(schema: Sequence[ParameterSpec]) -> dict[str, Value]:
    """Each parameter's default by name."""
    return {spec.name: spec.default for spec in schema}


def check_values(schema: Sequence[ParameterSpec], values: Mapping[str, object]) -> dict[str, Value]:
    """Validate a whole set of values (e.g. read from YAML) against the schema."""
    by_name = {spec.name: spec for spec in schema}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ParameterValueError(f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(by_name))}")
    merged = schema_defaults(schema)
    merged.update({name: by_name[name].check(value) for name, value in values.items()})
    return merged


def _flatten(tree: Mapping[str, object], prefix: str = "") -> dict[str, object]:
    flat: dict[str, object] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def _read_parameter_file(path: Path) -> Mapping[str, object]:
    try:
        document = load_yaml(path.read_text()) or {}
    except FileNotFoundError:
        raise GazeError(f"{path}: no such parameter file") from None
    except (OSError, yaml.YAMLError) as error:
        raise GazeError(f"{path}: not a readable YAML parameter file: {error}") from None
    if not isinstance(document, Mapping):
        raise GazeError(f"{path}: expected a mapping of node names to ros__parameters")
    return document


def _sections(path: Path) -> dict[str, dict[str, object]]:
    """The file's sections, each as written (`/**`, `node`, `/node`, ...), with flat parameter names."""
    sections = {}
    for key, section in _read_parameter_file(path).items():
        parameters = section.get("ros__parameters") if isinstance(section, Mapping) else None
        if isinstance(parameters, Mapping):
            sections[str(key)] = _flatten(parameters)
    return sections


def addresses(section: str, node_name: str, namespace: str = DEFAULT_NAMESPACE) -> bool:
    """Whether a section of a parameter file addresses the node `node_name` in `namespace`.

    rclpy's rule, on the node's fully qualified name: `/*` stands for one level and `/**` for any
    number, so `/**` addresses every node and `/**/gaze_sim` the driver in any namespace; a name
    without its leading slash is absolute (`gaze_sim` addresses /gaze_sim only).
    """
    pattern = section if section.startswith("/") else f"/{section}"
    fully_qualified = f"{namespace_name(namespace).rstrip('/')}/{node_name}"
    return re.fullmatch(pattern.replace("/*", r"(/\w+)"), fully_qualified) is not None


def misplaced_sections(path: Path | str, node_names: Iterable[str], namespace: str = DEFAULT_NAMESPACE) -> list[str]:
    """The sections of a file that name one of the nodes but miss it in `namespace`.

    rclpy ignores them without a word (`gaze_sim:` addresses /gaze_sim, not /head/gaze_sim): a
    user's file written for the root namespace would silently change nothing.
    """
    names = set(node_names)
    return [section for section in _sections(Path(path))
            if section.rpartition("/")[2] in names and not addresses(section, section.rpartition("/")[2], namespace)]


def _misplaced_error(path: Path, section: str, namespace: str) -> GazeError:
    node = section.rpartition("/")[2]
    return GazeError(f"{path}: section {section!r} does not address {namespace_name(namespace).rstrip('/')}/{node} "
                     f"(a name without a wildcard is absolute); write '/**/{node}' for the node in any namespace")


def _checked(schema: Sequence[ParameterSpec], values: dict[str, object], where: str) -> dict[str, object]:
    try:
        check_values(schema, values)
    except ParameterValueError as error:
        raise ParameterValueError(f"{where}: {error}") from None
    return values


def load_node_values(schema: Sequence[ParameterSpec], node_name: str, *files: Path | str,
                     namespace: str = DEFAULT_NAMESPACE) -> dict[str, Value]:
    """A node's values from ROS 2 YAML parameter files, checked, merged the way rclpy merges them.

    ROS-free, for tools that run a node's core offline. Each section that addresses the node counts
    (`/**`, `node`, `/node`, ...). A later file overrides an earlier one within the same section;
    the sections then apply in the order their names first appear over all the files, the later
    one winning. So with `/**` first in the first file (as in config/suite.yaml), every node's own
    section overrides it. A wildcard section gives each node only the names it declares (as rclpy
    does); in a section naming the node, an unknown name is a typo and refused. Errors name the
    file and section of a bad value; a section that names the node but misses it in `namespace`
    (e.g. `gaze_sim:` for /head/gaze_sim) is refused too.
    """
    known = {spec.name for spec in schema}
    merged: dict[str, dict[str, object]] = {}  # in order of first appearance
    for path in map(Path, files):
        for section, values in _sections(path).items():
            if not addresses(section, node_name, namespace):
                if section.rpartition("/")[2] == node_name:
                    raise _misplaced_error(path, section, namespace)
                continue
            values.pop("use_sim_time", None)  # every node has it; no schema lists it
            if "*" in section:
                values = {name: value for name, value in values.items() if name in known}
            merged.setdefault(section, {}).update(_checked(schema, values, f"{path}: {section}"))
    result: dict[str, object] = {}
    for section_values in merged.values():
        result.update(section_values)
    return check_values(schema, result)


CrossCheck = Callable[[Mapping[str, Value]], None]
Apply = Callable[[Mapping[str, Value], set[str]], None]


def _checked_change(by_name: Mapping[str, ParameterSpec], current: Mapping[str, Value],
                    parameters: Sequence[Parameter], cross_check: CrossCheck | None) -> dict[str, Value]:
    """`current` with the schema's `parameters` set, each checked by its spec, then all by `cross_check`."""
    proposed = dict(current)
    proposed.update({p.name: by_name[p.name].check(p.value) for p in parameters if p.name in by_name})
    if cross_check is not None:
        cross_check(proposed)
    return proposed


def declare_schema(
    node: Node, schema: Sequence[ParameterSpec], apply: Apply, cross_check: CrossCheck | None = None
) -> dict[str, Value]:
    """Declare every spec on `node`, validate the start-up values, and keep validating changes.

    `cross_check(values)` raises ParameterValueError where a rule spans parameters (e.g.
    eps_upper > eps_lower). `apply(values, changed_names)` runs after every accepted change,
    with the full, valid set. Returns the start-up values (ParameterValueError if any is bad).
    """
    by_name = {spec.name: spec for spec in schema}
    for spec in schema:
        node.declare_parameter(spec.name, spec.default, spec.descriptor())
    values = {spec.name: spec.check(node.get_parameter(spec.name).value) for spec in schema}
    if cross_check is not None:
        cross_check(values)
    current = dict(values)

    def on_set(parameters: list[Parameter]) -> SetParametersResult:
        try:
            _checked_change(by_name, current, parameters, cross_check)
        except ParameterValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def post_set(parameters: list[Parameter]) -> None:
        changed = {p.name for p in parameters if p.name in by_name}
        for name in changed:
            current[name] = by_name[name].check(node.get_parameter(name).value)
        if changed:
            apply(dict(current), changed)

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)
    return values
