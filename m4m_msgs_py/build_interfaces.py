"""Build an interface package (default m4m_msgs) and install it into the active virtualenv.

The ROS 2 Jazzy wheels from PyPI (requirements-ros.txt) carry ament_cmake and the rosidl
generators; with the system cmake and a C++ compiler this script configures, builds and installs
an interface package folder (`m4m_msgs_py/`, or one of `third_party_msgs/`) with install prefix
= `sys.prefix`, after which e.g. `import m4m_msgs.msg` works with no further environment
variables. A stamp holding the SHA-256 of the interface sources is
installed next to the package; when it matches, the script does nothing (idempotent).

Usage:
    .venv/bin/python m4m_msgs_py/build_interfaces.py [--package DIR] [--check] [--force]
        [--jobs N] [--build-dir DIR]

Exit status: 0 when the installed interfaces match the sources (built now or before); 1 with
--check when they are missing or stale; 2 when the environment or the build fails.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from pathlib import Path

DEFAULT_PACKAGE_DIR = Path(__file__).resolve().parent
BUILD_ROOT = DEFAULT_PACKAGE_DIR.parent / 'build'
SOURCE_PATTERNS = ('package.xml', 'CMakeLists.txt', 'msg/*.msg', 'srv/*.srv', 'action/*.action')
INTERFACE_KINDS = ('msg', 'srv', 'action')
LOCK_NAME = '.m4m_msgs_build.lock'


class BuildError(Exception):
    """The environment cannot build the interfaces, or a build step failed."""


def source_files(package_dir: Path) -> list[Path]:
    """Every file whose content defines the generated interfaces, in a stable order."""
    files = {path for pattern in SOURCE_PATTERNS for path in package_dir.glob(pattern)}
    return sorted(files, key=lambda path: path.relative_to(package_dir).as_posix())


def source_digest(package_dir: Path) -> str:
    """SHA-256 over the interface sources (relative paths and contents) and the Python version.

    Args:
        package_dir: the folder holding package.xml, CMakeLists.txt, msg/, srv/ and action/.
    """
    digest = hashlib.sha256(f'python {sys.version_info[0]}.{sys.version_info[1]}\n'.encode())
    for path in source_files(package_dir):
        content = path.read_bytes()
        header = f'{path.relative_to(package_dir).as_posix()} {len(content)}\n'
        digest.update(header.encode())
        digest.update(content)
    return digest.hexdigest()


def package_name(package_dir: Path) -> str:
    """The ``<name>`` of the package.xml in `package_dir`; `BuildError` if there is none."""
    manifest = package_dir / 'package.xml'
    try:
        name = ET.parse(manifest).getroot().findtext('name')
    except (OSError, ET.ParseError) as err:
        msg = f'{manifest}: cannot read the package name ({err})'
        raise BuildError(msg) from err
    if not name:
        msg = f'{manifest}: no <name>'
        raise BuildError(msg)
    return name.strip()


def stamp_path(prefix: Path, name: str) -> Path:
    """Where the source digest of package `name` is stamped under `prefix`."""
    return prefix / 'share' / name / f'{name}_sources.sha256'


def installed_digest(prefix: Path, name: str) -> str | None:
    """The source digest stamped at the last install of `name` into `prefix`, if intact."""
    stamp = stamp_path(prefix, name)
    package = next(prefix.glob(f'lib/python3*/site-packages/{name}/__init__.py'), None)
    if package is None or not stamp.is_file():
        return None
    return stamp.read_text(encoding='utf-8').strip()


def active_prefix() -> Path:
    """The active virtual environment's prefix; `BuildError` outside a virtual environment."""
    if sys.prefix == sys.base_prefix:
        msg = (
            f'{sys.executable} is not a virtual environment; run this script with the '
            "project's .venv/bin/python (it installs into sys.prefix)"
        )
        raise BuildError(msg)
    return Path(sys.prefix)


def check_tools(prefix: Path) -> None:
    """Raise `BuildError` naming what is missing to build: cmake, a C++ compiler, ament_cmake."""
    if shutil.which('cmake') is None:
        msg = 'cmake not found on PATH (Debian/Ubuntu: apt-get install cmake)'
        raise BuildError(msg)
    if not any(shutil.which(name) for name in ('c++', 'g++', 'clang++')):
        msg = 'no C++ compiler found on PATH (Debian/Ubuntu: apt-get install g++)'
        raise BuildError(msg)
    if not (prefix / 'share' / 'ament_cmake' / 'cmake').is_dir():
        msg = (
            f'ament_cmake is not installed in {prefix}; '
            f'run: {sys.executable} -m pip install -r requirements-ros.txt'
        )
        raise BuildError(msg)


def build_environment(prefix: Path) -> dict[str, str]:
    """The process environment with `prefix` first on CMAKE_PREFIX_PATH and AMENT_PREFIX_PATH."""
    env = dict(os.environ)
    for variable in ('CMAKE_PREFIX_PATH', 'AMENT_PREFIX_PATH'):
        paths = [p for p in env.get(variable, '').split(os.pathsep) if p and p != str(prefix)]
        env[variable] = os.pathsep.join([str(prefix), *paths])
    return env


def discard_foreign_build_dir(build_dir: Path, package_dir: Path) -> None:
    """Remove `build_dir` if its CMake cache was configured from another source folder."""
    cache = build_dir / 'CMakeCache.txt'
    if not cache.is_file():
        return
    expected = f'CMAKE_HOME_DIRECTORY:INTERNAL={package_dir}'
    if expected not in cache.read_text(encoding='utf-8', errors='replace').splitlines():
        shutil.rmtree(build_dir)


def run(command: Sequence[str], env: dict[str, str]) -> None:
    """Run one build step, raising `BuildError` with the command line if it fails."""
    print('+', ' '.join(command), flush=True)
    completed = subprocess.run(command, env=env, check=False)
    if completed.returncode != 0:
        msg = f'{" ".join(command)} failed with exit status {completed.returncode}'
        raise BuildError(msg)


def build_and_install(prefix: Path, package_dir: Path, build_dir: Path, jobs: int) -> None:
    """Configure, build and install the package into `prefix`, then stamp the install."""
    check_tools(prefix)
    env = build_environment(prefix)
    discard_foreign_build_dir(build_dir, package_dir)
    digest = source_digest(package_dir)
    name = package_name(package_dir)
    python = prefix / 'bin' / 'python'
    run(
        [
            'cmake',
            '-S',
            str(package_dir),
            '-B',
            str(build_dir),
            f'-DCMAKE_INSTALL_PREFIX={prefix}',
            f'-DPython3_EXECUTABLE={python}',
            '-DBUILD_TESTING=OFF',
        ],
        env,
    )
    run(['cmake', '--build', str(build_dir), f'-j{jobs}'], env)
    run(['cmake', '--install', str(build_dir)], env)
    kinds = [kind for kind in INTERFACE_KINDS if (package_dir / kind).is_dir()]
    probe = 'import ' + ', '.join(f'{name}.{kind}' for kind in kinds)
    run([str(python), '-c', probe], env)
    stamp = stamp_path(prefix, name)
    stamp.parent.mkdir(parents=True, exist_ok=True)
    stamp.write_text(digest + '\n', encoding='utf-8')


@contextlib.contextmanager
def exclusive_lock(prefix: Path) -> Iterator[None]:
    """Hold an exclusive lock on `prefix` so concurrent runs (e.g. pytest workers) build once."""
    with (prefix / LOCK_NAME).open('a') as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        '--package',
        type=Path,
        default=DEFAULT_PACKAGE_DIR,
        help=f'the interface package folder (default {DEFAULT_PACKAGE_DIR})',
    )
    parser.add_argument(
        '--check', action='store_true', help='only report whether the install is up to date'
    )
    parser.add_argument('--force', action='store_true', help='rebuild even if up to date')
    parser.add_argument('--jobs', type=int, default=2, help='parallel build jobs (default 2)')
    parser.add_argument(
        '--build-dir',
        type=Path,
        default=None,
        help=f'CMake build folder (default {BUILD_ROOT}/msgs for m4m_msgs, else '
        f'{BUILD_ROOT}/<package>)',
    )
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f'--jobs must be >= 1, got {args.jobs}')
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Build and install the package unless the installed stamp matches the sources."""
    args = parse_args(argv)
    package_dir = args.package.resolve()
    name = package_dir.name
    try:
        name = package_name(package_dir)
        build_dir = args.build_dir or BUILD_ROOT / ('msgs' if name == 'm4m_msgs' else name)
        prefix = active_prefix()
        wanted = source_digest(package_dir)
        if args.check:
            up_to_date = installed_digest(prefix, name) == wanted
            state = 'up to date' if up_to_date else 'missing or stale'
            print(f'{name}: {state} in {prefix}')
            return 0 if up_to_date else 1
        with exclusive_lock(prefix):
            if installed_digest(prefix, name) == wanted and not args.force:
                print(f'{name}: up to date in {prefix} (sources {wanted[:12]})')
                return 0
            started = time.monotonic()
            build_and_install(prefix, package_dir, build_dir.resolve(), args.jobs)
    except BuildError as error:
        print(f'{name}: {error}', file=sys.stderr)
        return 2
    elapsed = time.monotonic() - started
    print(f'{name}: built and installed into {prefix} in {elapsed:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
