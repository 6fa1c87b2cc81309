"""Figures (matplotlib, Agg backend): the only part of the package that imports matplotlib.

One module per topic (``plan_plot`` for the environment, tube and trajectory,
``certificate_plots`` for thesis figures 5.4, 5.7 and 5.8, ...);
each takes core objects and writes or returns a figure, so the core never needs matplotlib.
"""
