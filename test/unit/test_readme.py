"""The README's parameter tables are those the schemas generate."""

from __future__ import annotations

from gaze_control.tools.parameter_table import NODE_SCHEMAS, table

from conftest import REPO


def test_every_node_schema_table_is_in_the_readme() -> None:
    readme = (REPO / "README.md").read_text()
    for node, schema in NODE_SCHEMAS.items():
        stale = f"README table of {node} is stale: run python -m gaze_control.tools.parameter_table"
        assert table(schema) in readme, stale
