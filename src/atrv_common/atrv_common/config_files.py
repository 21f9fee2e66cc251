"""Where the params files live: installed with atrv_bringup, found through the ament index.

Every node that reads a file of the bring-up (robot.yaml, doors.yaml) has a parameter naming
the file; an empty value means the installed copy, so a robot and a laptop read the same files
without guessing where the checkout is. Other installed data (the robot description's xacro)
is found the same way (`package_share_dir`).
"""

from __future__ import annotations

import os
from pathlib import Path

BRINGUP_PACKAGE = 'atrv_bringup'


def package_share_dir(package: str) -> Path:
    """share/<package> of the sourced workspace; a package not in the ament index is an error
    naming it."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise FileNotFoundError(
            f'package {package!r} is not in the ament index (AMENT_PREFIX_PATH): '
            'source the workspace (scripts/env.sh or install/setup.bash) or name the file '
            'explicitly') from None


def bringup_config_dir() -> Path:
    """share/atrv_bringup/config of the sourced workspace."""
    return package_share_dir(BRINGUP_PACKAGE) / 'config'


def config_file(name: str, override: str | os.PathLike[str] | None = None) -> Path:
    """`override` when given (a path, relative to the working directory), else the installed
    config/<name>. A file that does not exist is an error naming the path."""
    path = Path(override) if override else bringup_config_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f'{name}: no such file {path}')
    return path


def config_file_parameter(param: str, value: str, name: str) -> Path:
    """`config_file` for a node's file parameter `param` ('' = the installed `name`); a missing
    file is a ParameterError naming the parameter, so start-up fails as for any bad value."""
    from atrv_common.params import ParameterError
    try:
        return config_file(name, value or None)
    except FileNotFoundError as exc:
        raise ParameterError(param, str(exc)) from None
