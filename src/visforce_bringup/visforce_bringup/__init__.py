"""Experiments and bringup of both papers.

The launch files and parameter files (the repository's ``config/``, installed in
``share/visforce_bringup/config/``), the in-process episodes (cores only, no DDS), the demos
that run the ROS graphs, the comparisons, reports, metrics and benches. This is the only
package that imports the simulator, the vision and the control packages together.
"""
