"""The release's Python packages as a user gets them: installed from the
wheels alone, in a venv with no Rust and no checkout on the path. Run by
tests/release/check (which cuts PATH down first):

    python smoke.py VERSION OUT_DIR

Checks that every package has the release's version; that the kit finds
the ``mrldm`` the mrldm-bin wheel installed (no ``--mrldm``, no
``MRLDM_BIN``) and that it says the version; that a ``Service`` started by
the kit answers the example Python host (examples/python-host/host.py);
and that a highway-env episode of ``mrldm-merge-v0`` runs with mrldm's
lags answering. Prints one JSON line of what it saw.
"""

import importlib.metadata
import json
import os
import subprocess
import sys
import sysconfig

VERSION, OUT = sys.argv[1], sys.argv[2]
HERE = os.path.dirname(os.path.abspath(__file__))
HOST = os.path.join(HERE, "..", "..", "examples", "python-host", "host.py")


def check(ok: bool, what: str) -> None:
    if not ok:
        sys.exit(f"release smoke test: {what}")


def versions() -> dict[str, str]:
    found = {d: importlib.metadata.version(d) for d in ("mrldm", "mrldm-bin", "mrldm-sumo", "mrldm-highway")}
    check(all(v == VERSION for v in found.values()), f"versions {found}, expected {VERSION}")
    return found


def binary() -> str:
    import mrldm_bin
    from mrldm.service import mrldm_binary

    check("MRLDM_BIN" not in os.environ, "MRLDM_BIN is set")
    exe = mrldm_binary()
    check(exe == mrldm_bin.find_mrldm_bin(), f"the kit found {exe}, the wheel installed {mrldm_bin.find_mrldm_bin()}")
    check(os.path.dirname(exe) == sysconfig.get_path("scripts"), f"{exe} is not in the venv's scripts directory")
    said = subprocess.run([exe, "--version"], capture_output=True, text=True, check=True).stdout.strip()
    check(said.startswith(f"mrldm {VERSION} (commit "), f"mrldm --version says {said!r}")
    return said


def kit_host() -> dict[str, int]:
    from mrldm.service import Service

    prefix = f"release-smoke-{os.getpid()}"
    service = Service(prefix)
    try:
        out = subprocess.run([sys.executable, HOST, prefix, "200"], capture_output=True, text=True, timeout=120)
        check(out.returncode == 0, f"the example host failed:\n{out.stderr}")
        words = out.stdout.split()
        counts = {words[i]: int(words[i + 1]) for i in range(0, 6, 2)}
        check(counts["answered"] > 0 and counts["lag_decisions"] > 0, f"the example host saw {out.stdout!r}")
        service.check()
    finally:
        service.close()
    return counts


def highway_episode() -> dict[str, int]:
    import gymnasium
    import mrldm_highway  # noqa: F401  (registers mrldm-merge-v0)

    env = gymnasium.make("mrldm-merge-v0", profile="aggressive", ego="idm")
    answered = steps = 0
    try:
        env.reset(seed=3)
        done = False
        while not done and steps < 60:
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            done = terminated or truncated
            steps += 1
            answered = int(info["mrldm"]["counts"].get("answered", 0))
            check(info["mrldm"]["service_alive"] is True, "the episode's service died")
    finally:
        env.close()
    check(answered > 0, f"no frame of {steps} answered by mrldm")
    return {"steps": steps, "answered": answered}


def main() -> None:
    os.makedirs(OUT, exist_ok=True)
    seen = {"versions": versions(), "binary": binary(), "kit_host": kit_host(), "highway": highway_episode()}
    with open(os.path.join(OUT, "smoke.json"), "w") as f:
        json.dump(seen, f)
    print(json.dumps(seen))


if __name__ == "__main__":
    main()
