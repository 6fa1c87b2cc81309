"""mocap_bridge: see README.md (node suite)."""
