"""``python -m mrldm_bin ARGS``: runs the installed ``mrldm ARGS``."""

import os
import sys

from mrldm_bin import find_mrldm_bin

if __name__ == "__main__":
    binary = find_mrldm_bin()
    os.execv(binary, [binary, *sys.argv[1:]])
