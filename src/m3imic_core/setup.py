from setuptools import find_packages, setup

package_name = "m3imic_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["policies/*.safetensors", "policies/*.md"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "README.md"]),
    ],
    install_requires=["setuptools", "numpy", "mujoco", "torch"],
    zip_safe=False,
    maintainer="M3imic developers",
    maintainer_email="dev@m3imic.dev",
    description="ROS-free G1 facts shared by M3imic training and deployment.",
    license="Apache-2.0",
    tests_require=["pytest"],
    extras_require={"test": ["pytest"]},  # what colcon reads (setuptools >= 72 drops tests_require)
)
