from setuptools import find_packages, setup

PACKAGE = "lab_viewer"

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
    description="Live view of a run in Foxglove: the graph's topics over Foxglove's WebSocket "
                "protocol, decimated to a viewer's rate.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "viewer_node = lab_viewer.node:main",
        ],
    },
)
