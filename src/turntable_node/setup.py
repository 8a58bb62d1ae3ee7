from setuptools import find_packages, setup

PACKAGE = "turntable_node"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/urdf", ["urdf/ac3350.urdf"]),  # recorder_node's /robot_description
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="labtwin",
    maintainer_email="labtwin@example.org",
    description="AC3350 three-axis motion simulator.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "turntable_node = turntable_node.node:main",
        ],
    },
)
