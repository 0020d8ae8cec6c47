"""ROS 2 Jazzy nodes of et-isolation: thin wrappers that move samples between topics and offline_opt's maths."""
