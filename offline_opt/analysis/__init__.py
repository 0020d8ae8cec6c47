"""Recorded runs: rosbag2 (MCAP) bags written and read without ROS, their repair, streaming Welch,
the expected Welch estimate, and ``etiso analyze`` (the bag's spectra beside the prediction and xi).

May import: offline_opt.plant, offline_opt.models, offline_opt.runtime, offline_opt.atomic, plotting
(lazily), numpy, scipy, rosbags, mcap.  Never the synthesis or export.
"""
