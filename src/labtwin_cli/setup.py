import re

from setuptools import find_packages, setup
from setuptools.dist import Distribution

PACKAGE = "labtwin_cli"
_BuildScripts = Distribution().get_command_class("build_scripts")


class BuildScripts(_BuildScripts):
    """scripts/labtwin with the building Python in its first line, flags kept: setuptools
    >= 70 writes `#!python` for a wheel installer to replace, which `setup.py install`
    (colcon) never does; older ones write the interpreter themselves (left as they are)."""

    def copy_scripts(self):  # noqa: ANN201 (distutils' signature)
        outfiles, updated = super().copy_scripts()
        for path in outfiles:
            with open(path, encoding="utf-8") as fh:
                first, rest = fh.readline(), fh.read()
            match = re.fullmatch(r"#!python(\s.*)?\n", first)
            if match and self.executable and self.executable != "python":
                with open(path, "w", encoding="utf-8") as fh:
                    fh.write(f"#!{self.executable}{match.group(1) or ''}\n{rest}")
        return outfiles, updated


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
    description="The labtwin command: runner of the node graph and offline tools.",
    license="Apache-2.0",
    # Not a console_scripts entry: the launcher holds SIGINT / SIGTERM through python's
    # start-up (scripts/labtwin, labtwin.early_signals).
    scripts=["scripts/labtwin"],
    cmdclass={"build_scripts": BuildScripts},
)
