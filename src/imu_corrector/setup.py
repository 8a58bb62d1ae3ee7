from setuptools import find_packages, setup

PACKAGE = "imu_corrector"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="labtwin",
    maintainer_email="labtwin@example.org",
    description="Applies a labtwin calibration (results.yaml) to raw sensor_msgs/Imu.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "imu_corrector = imu_corrector.node:main",
        ],
    },
)
