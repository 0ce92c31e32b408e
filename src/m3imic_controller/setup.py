from glob import glob

from setuptools import find_packages, setup

package_name = "m3imic_controller"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "README.md"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "torch", "threadpoolctl"],
    zip_safe=False,
    maintainer="M3imic developers",
    maintainer_email="dev@m3imic.dev",
    description="The 50 Hz multi-modal M3imic policy node with its safety state machine.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "policy_node = m3imic_controller.node:main",
            "leg_odometry_node = m3imic_controller.leg_odometry_node:main",
        ],
    },
)
