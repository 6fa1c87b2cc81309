"""Transport layer: message types, QoS, and the two backends (rclpy, Cyclone DDS) behind one interface.

Nodes use only :func:`create_node` and what it returns (see ``interface.py``);
nothing outside this package knows which backend runs.
"""
