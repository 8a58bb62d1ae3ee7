from setuptools import find_packages, setup

PACKAGE = "acutrol_driver"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    # pip deps (not checked here, as for the other packages): pyvisa==1.16.2, pyvisa-py==0.8.1
    # from the project's requirements.txt (Debian/rosdep: python3-pyvisa, python3-pyvisa-py)
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="labtwin",
    maintainer_email="labtwin@example.org",
    description="ROS 2 driver of the ACUTROL3000 motion controller (ACL over pyvisa).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "acutrol_driver = acutrol_driver.node:main",
        ],
    },
)
