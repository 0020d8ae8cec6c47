"""ament_python build of the nodes, for `colcon build` and `ros2 run et_isolation_nodes NAME`.

The maths they call live in offline_opt (pip install the et-isolation project into the same Python).
"""
from setuptools import setup

PACKAGE = "et_isolation_nodes"
NODES = ["ground_playback", "plant_sim", "hoqi_sensor", "omnisens_sensor", "t360_sensor", "brs_sensor",
         "controller", "recorder", "bag_replay"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", ["config/omnisens_params.yaml", "config/brs_t360_params.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="et-isolation developers",
    maintainer_email="et-isolation@example.org",
    description="et-isolation ROS 2 nodes",
    license="MIT",
    entry_points={"console_scripts": [f"{n} = {PACKAGE}.{n}:main" for n in NODES]},
)
