"""ament_python packaging of ppc_controller_pkg (the pure core, the controller node, the presets)."""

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
        # The presets of the repository's config/, found by package name (launch files).
        ("share/" + package_name + "/config", sorted(glob("../config/*.yaml"))),
        ("share/" + package_name + "/urdf", glob(package_name + "/urdf/*.urdf")),
    ],
    install_requires=["setuptools"],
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
