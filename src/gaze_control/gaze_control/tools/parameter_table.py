"""Print the README's parameter tables from the node schemas (the schemas are the source)."""

from __future__ import annotations

from collections.abc import Sequence

from gaze_control.nodes.controller_schema import SCHEMA as CONTROLLER_SCHEMA
from gaze_control.nodes.estimator_schema import PARAMETER_ESTIMATOR_SCHEMA, STATE_ESTIMATOR_SCHEMA
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.parameters import ParameterSpec
from gaze_sim.schema import SCHEMA as SIM_SCHEMA

NODE_SCHEMAS: dict[str, Sequence[ParameterSpec]] = {
    "gaze_sim": SIM_SCHEMA,
    "parameter_estimator": PARAMETER_ESTIMATOR_SCHEMA,
    "state_estimator": STATE_ESTIMATOR_SCHEMA,
    "gaze_controller": CONTROLLER_SCHEMA,
}


def generic_name(name: str) -> str:
    """`pan.inertia` -> `<joint>.inertia`: the table lists per-joint parameters once."""
    head, _, rest = name.partition(".")
    return f"<joint>.{rest}" if head in JOINTS and rest else name


def table(schema: Sequence[ParameterSpec]) -> str:
    """The schema as a markdown table, each per-joint parameter once."""
    rows = ["| parameter | default | unit | allowed | description |", "|---|---|---|---|---|"]
    seen: set[str] = set()
    for spec in schema:
        name = generic_name(spec.name)
        if name in seen:
            continue
        seen.add(name)
        note = " (read-only)" if spec.read_only else ""
        default = f"{spec.default:.4g}" if isinstance(spec.default, float) else str(spec.default)
        rows.append(f"| `{name}` | {default} | {spec.unit} | {spec.allowed()} | {spec.description}{note} |")
    return "\n".join(rows)


def main() -> None:
    """Print the tables of every node."""
    for node, schema in NODE_SCHEMAS.items():
        print(f"#### `{node}`\n\n{table(schema)}\n")


if __name__ == "__main__":
    main()
