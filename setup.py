"""A minimal setup.py for colcon on a full ROS 2 install.

colcon cannot build pyproject-only ament_python packages (colcon-core#208). Everything
else lives in pyproject.toml, which stays authoritative: this file only adds the ROS install
artefacts as data files (the ament index marker, package.xml, config and URDF under
share/m4m_ros). A non-editable pip install writes them into the prefix too; for editable
installs `m4m_ros.install_layout` writes the same layout (plus lib/m4m_ros launchers).
"""

from pathlib import Path

from setuptools import setup

PACKAGE = 'm4m_ros'
HERE = Path(__file__).resolve().parent


def _files(folder: str) -> list[str]:
    return sorted(str(p.relative_to(HERE)) for p in (HERE / folder).glob('*') if p.is_file())


setup(
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', _files('config')),
        (f'share/{PACKAGE}/urdf', _files('urdf')),
    ],
)
