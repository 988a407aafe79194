"""ament_python package and plain pip package for payload_id.

ROS 2 users: ``colcon build`` then ``ros2 run payload_id simulator`` / ``identifier``.
Python users: ``pip install .[dds,bag,plot,test]`` then ``payload-id demo``.
rclpy is never a pip dependency: on a ROS 2 system it comes from the ROS 2 installation.
"""
import os
import runpy
from glob import glob

from setuptools import find_packages, setup

package_name = "payload_id"
# the extras are defined once, in the package (its install hints name their packages)
EXTRAS = runpy.run_path(os.path.join(os.path.dirname(os.path.abspath(__file__)), package_name,
                                     "extras.py"))["EXTRAS"]

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "benchmarks"]),
    package_data={"payload_id": ["ros/dds/*.xml", "data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/msg_configs", glob("msg_configs/*.yaml")),
    ],
    python_requires=">=3.10",
    install_requires=["setuptools", "numpy>=1.21", "scipy>=1.8", "PyYAML>=5.4"],
    extras_require=EXTRAS,
    zip_safe=True,
    maintainer="payload_id developers",
    maintainer_email="payload-id@example.com",
    description="On-line payload mass and inertia identification for a flexible manipulator "
    "(OKID/ERA complex eigenvalues + payload least squares), as ROS 2 nodes and a Python library.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "simulator = payload_id.ros.executables:simulator_main",
            "identifier = payload_id.ros.executables:identifier_main",
            "payload-id = payload_id.cli:main",
        ],
    },
)
