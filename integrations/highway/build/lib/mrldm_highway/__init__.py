"""mrldm lags in highway-env (docs/HIGHWAY.md).

Importing the package registers ``mrldm-merge-v0`` with gymnasium:

    import gymnasium, mrldm_highway
    env = gymnasium.make("mrldm-merge-v0", profile="aggressive")
"""

import gymnasium

from .env import MrldmMergeEnv, MrldmRoad, MrldmVehicle
from .frame import Frame

gymnasium.register(id="mrldm-merge-v0", entry_point="mrldm_highway.env:MrldmMergeEnv")

__all__ = ["Frame", "MrldmMergeEnv", "MrldmRoad", "MrldmVehicle"]
