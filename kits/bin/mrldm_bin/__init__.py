"""The ``mrldm`` executable this wheel installed: :func:`find_mrldm_bin`.

The wheel puts ``mrldm`` into the environment's scripts directory (the
venv's ``bin/``), so it is on the PATH of an activated venv; a program run
as ``venv/bin/python script.py`` without activation finds it here.
"""

import os
import sys
import sysconfig

__all__ = ["find_mrldm_bin"]

_EXE = "mrldm" + (sysconfig.get_config_var("EXE") or "")


def find_mrldm_bin() -> str:
    """The path of the installed ``mrldm`` executable; ``FileNotFoundError``
    when the scripts directory of every install scheme lacks it."""
    candidates = [sysconfig.get_path("scripts")]
    # pip install --user.
    user_scheme = f"{os.name}_user"
    if user_scheme in sysconfig.get_scheme_names():
        candidates.append(sysconfig.get_path("scripts", scheme=user_scheme))
    # pip install --target DIR: DIR/bin beside DIR/mrldm_bin.
    candidates.append(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bin"))
    for directory in candidates:
        path = os.path.join(directory, _EXE)
        if os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    raise FileNotFoundError(f"no {_EXE} in {', '.join(candidates)}: reinstall mrldm-bin ({sys.executable} -m pip)")
