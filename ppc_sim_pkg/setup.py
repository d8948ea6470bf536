"""ament_python packaging of ppc_sim_pkg (sim, offline runner, recorder, analysis, launch, presets).

Every installed file is inside this package: the presets of ``config/`` (the repository's
top-level ``config`` is a link to it) and the launch file go to ``share/ppc_sim_pkg``.
``colcon test`` runs pytest here (the ``test`` extra), which collects the repository's
suite through ``test``, a link to ``../tests``.
"""

from glob import glob

from setuptools import find_packages, setup

package_name = "ppc_sim_pkg"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # The presets (they configure both nodes and the scenario), found by package name.
        ("share/" + package_name + "/config", sorted(glob("config/*.yaml"))),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="PPC founding engineers",
    maintainer_email="ppc@example.com",
    description="Simulated 3-DOF arm node, offline runner, recorder and analysis of the PPC product.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = ppc_sim_pkg.sim_node:main",
            "ppc-simulate = ppc_sim_pkg.simulate:main",
            "ppc-check = ppc_sim_pkg.check:main",
            "ppc-tune = ppc_sim_pkg.tune:main",
            "recorder = ppc_sim_pkg.recorder:main",
            "ppc-record = ppc_sim_pkg.recorder:main",
            "ppc-analyze = ppc_sim_pkg.analyze:main",
            "ppc-campaign = ppc_sim_pkg.campaign:main",
        ],
    },
)
