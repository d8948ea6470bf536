"""ament_python packaging of ppc_controller_pkg (the pure core, the controller node, the paper's URDF).

Only this package's own files are installed: the URDF and the DDS profiles (package data,
and the URDF in ``share/ppc_controller_pkg/urdf``). The presets belong to ppc_sim_pkg.
"""

from glob import glob

from setuptools import find_packages, setup

package_name = "ppc_controller_pkg"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["urdf/*.urdf", "ros_glue/dds/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/urdf", glob(package_name + "/urdf/*.urdf")),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="PPC founding engineers",
    maintainer_email="ppc@example.com",
    description="Task-space PID regulation with prescribed performance: core, model, controller node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller_node = ppc_controller_pkg.controller_node:main",
        ],
    },
)
