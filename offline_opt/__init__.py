"""et-isolation's maths: design, export and analysis of the ET platform's active isolation, without ROS.

Subpackages, each importing only those above it in this list: ``runtime`` (numpy only: what the
controller node runs), ``models``, ``plant``, ``synthesis``, ``export``, ``analysis``; top-level modules
``errors``, ``config``, ``atomic``, ``statespace`` (foundations), ``plotting`` (matplotlib, lazily),
``optimize`` (the ``etiso optimize`` pipeline) and ``cli`` (the ``etiso`` command).  Nothing here imports
rclpy or et_isolation_nodes (tested).
"""
