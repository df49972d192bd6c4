"""Write the ament index layout of ``m4m_ros`` into an install prefix (default: this venv).

``ros2 run`` and ``launch_ros`` find a package's executables by two artefacts under a prefix
on ``AMENT_PREFIX_PATH`` (docs/ros.md, "Conventions"): the marker
``share/ament_index/resource_index/packages/m4m_ros`` and executables in ``lib/m4m_ros/``.
pip puts console scripts in ``bin/`` and writes no marker, so this step (``make setup`` runs
it) adds, idempotently:

- ``share/ament_index/resource_index/packages/m4m_ros`` (empty marker),
- ``lib/m4m_ros/<exe>`` for every console script of the ``m4m_ros`` package: a small
  launcher that execs ``<prefix>/bin/<exe>``, or runs the entry point's function with this
  Python where that script is missing,
- ``share/m4m_ros/package.xml``, ``share/m4m_ros/config/*``, ``share/m4m_ros/urdf/*``.

Usage: ``python -m m4m_ros.install_layout [--prefix PREFIX] [--source DIR]``.
"""

from __future__ import annotations

import argparse
import shutil
import stat
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points
from pathlib import Path

PACKAGE = 'm4m_ros'
LAUNCHER_MARK = '# m4m_ros launcher written by m4m_ros.install_layout'
SHARED_FOLDERS = ('config', 'urdf')


def executables() -> dict[str, str]:
    """Console script name → ``module:function`` for every entry point into ``m4m_ros``."""
    return {
        ep.name: ep.value
        for ep in entry_points(group='console_scripts')
        if ep.value.split(':')[0].split('.')[0] == PACKAGE
    }


def launcher_text(prefix: Path, name: str, target: str) -> str:
    """The shell launcher of one executable."""
    script = prefix / 'bin' / name
    if script.is_file():
        command = f'exec "{script}" "$@"'
    else:
        module, function = target.split(':')
        code = f'import sys; from {module} import {function}; sys.exit({function}())'
        command = f'exec "{sys.executable}" -c \'{code}\' "$@"'
    return f'#!/bin/sh\n{LAUNCHER_MARK}\n{command}\n'


def _copy_tree_files(source: Path, destination: Path) -> list[Path]:
    written = []
    destination.mkdir(parents=True, exist_ok=True)
    for path in sorted(source.glob('*')):
        if path.is_file():
            target = destination / path.name
            shutil.copyfile(path, target)
            written.append(target)
    return written


def install_layout(prefix: Path, source: Path) -> list[Path]:
    """Write the layout (see the module docstring); returns the files written.

    Args:
        prefix: the install prefix (e.g. the venv).
        source: the source checkout holding ``package.xml``, ``config/`` and ``urdf/``.

    Raises:
        FileNotFoundError: if ``source`` has no ``package.xml``.
    """
    prefix, source = prefix.absolute(), source.absolute()
    manifest = source / 'package.xml'
    if not manifest.is_file():
        msg = f'{manifest} not found: pass --source with the m4m checkout'
        raise FileNotFoundError(msg)
    written = []
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text('', encoding='utf-8')
    written.append(marker)
    share = prefix / 'share' / PACKAGE
    share.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(manifest, share / 'package.xml')
    written.append(share / 'package.xml')
    for folder in SHARED_FOLDERS:
        if (source / folder).is_dir():
            written += _copy_tree_files(source / folder, share / folder)
    lib = prefix / 'lib' / PACKAGE
    lib.mkdir(parents=True, exist_ok=True)
    wanted = executables()
    for stale in lib.iterdir():
        if stale.name not in wanted and LAUNCHER_MARK in _head(stale):
            stale.unlink()
    for name, target in sorted(wanted.items()):
        launcher = lib / name
        launcher.write_text(launcher_text(prefix, name, target), encoding='utf-8')
        mode = launcher.stat().st_mode
        launcher.chmod(mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
        written.append(launcher)
    return written


def _head(path: Path) -> str:
    try:
        with path.open(encoding='utf-8') as handle:
            return handle.read(200)
    except (OSError, UnicodeDecodeError):
        return ''


def main(args: Sequence[str] | None = None) -> int:
    """Command line entry point."""
    parser = argparse.ArgumentParser(prog='python -m m4m_ros.install_layout')
    parser.add_argument('--prefix', type=Path, default=Path(sys.prefix))
    parser.add_argument('--source', type=Path, default=Path(__file__).resolve().parents[1])
    options = parser.parse_args(args)
    try:
        written = install_layout(options.prefix, options.source)
    except (FileNotFoundError, OSError) as err:
        print(f'install_layout: {err}', file=sys.stderr)
        return 1
    launchers = sum(
        1 for p in written if p.parent.name == PACKAGE and p.parent.parent.name == 'lib'
    )
    print(f'm4m_ros layout in {options.prefix}: {launchers} executables in lib/{PACKAGE}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
