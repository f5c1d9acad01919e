"""The Python kit's lifecycle: which files close() removes, a Host dropped
without close(), a Host still open at exit, and the fifth host.

Usage: kit_lifecycle.py PREFIX. Prints one line per check; exits non-zero
on the first failure."""

import subprocess
import sys

from mrldm import Host, TooManyPeers
from mrldm.host import _global_mgmt_files

prefix = sys.argv[1]
other = prefix + "_b"  # a prefix that the old glob "<prefix>_*" also matched


def exists(p):
    return bool(_global_mgmt_files(p))


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        sys.exit(1)


b = Host(other)
a = Host(prefix)
check(exists(prefix) and exists(other), "both prefixes have their file while hosts are open")
a.close()
check(not exists(prefix), "close() removes its prefix's file")
check(exists(other), f"close() of {prefix!r} leaves {other!r}'s file")
b.close()
b.close()
check(not exists(other), "closing twice is fine, and the other prefix's file goes with its host")

h = Host(prefix)
del h
check(not exists(prefix), "a Host dropped without close() removes its file")

hosts = [Host(prefix) for _ in range(4)]
try:
    Host(prefix)
    check(False, "a fifth host is refused")
except TooManyPeers as e:
    check("4 hosts connected" in str(e) and f"mrldm clean --prefix {prefix}" in str(e), f"the fifth host: {e}")
for h in hosts:
    h.close()
check(not exists(prefix), "the four hosts' close() leaves no file")

code = f"import mrldm\nhost = mrldm.Host({prefix!r})\nprint('open', flush=True)\n"
out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
check(out.returncode == 0 and "open" in out.stdout, f"a process exits with a Host open: {out.stderr.strip()}")
check(not exists(prefix), "a Host open at interpreter exit is closed, its file removed")
print("kit lifecycle: all checks passed")
