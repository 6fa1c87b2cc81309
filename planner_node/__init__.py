"""planner_node: see README.md (node suite)."""
