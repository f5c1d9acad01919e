"""How a highway-env script that uses mrldm-merge-v0 ends, and what its
service does then; run by tests/it/highway.rs, which finds the mrldm
executable through MRLDM_BIN.

    python highway_lifecycle.py exit HOW OUT.json
    python highway_lifecycle.py killed OUT.json
    python highway_lifecycle.py two OUT.json
    python highway_lifecycle.py misuse OUT.json
    python highway_lifecycle.py collision OUT.json

``exit``: an environment started by the script (its own service), a few
steps, the service's pid and prefix written to OUT.json, then the script
ends by HOW: return, frozen_close (the service stopped with SIGSTOP,
then env.close()), exception, sys_exit, os_exit, sigint, sigterm,
sighup, sigkill; the caller checks that the service and its shared
memory are gone. ``killed``: the service killed mid-episode. ``two``:
two environments, with their own prefixes and with one on purpose.
``misuse``: step after close, a bad prefix. ``collision``: the episode
where two lags once crashed into each other.
"""

import json
import os
import signal
import sys
import warnings

import gymnasium
import mrldm_highway  # noqa: F401 (registers mrldm-merge-v0)


def make(**config):
    return gymnasium.make("mrldm-merge-v0", ego="idm", config={"mrldm_deadline_s": 0.2, **config})


def steps(env, n):
    info = {}
    for _ in range(n):
        _, _, terminated, truncated, info = env.step(1)
        if terminated or truncated:
            env.reset()
    return info


def exit_by(how, out):
    env = make()
    env.reset(seed=1)
    steps(env, 5)
    link = env.unwrapped.link
    json.dump({"pid": link.service.proc.pid, "prefix": link.prefix}, open(out, "w"))
    sys.stdout.flush()
    if how == "return":
        return 0
    if how == "frozen_close":
        os.kill(link.service.proc.pid, signal.SIGSTOP)
        env.close()
        return 0
    if how == "exception":
        raise RuntimeError("a training script's bug")
    if how == "sys_exit":
        sys.exit(3)
    if how == "os_exit":
        os._exit(4)
    signals = {"sigint": signal.SIGINT, "sigterm": signal.SIGTERM, "sighup": signal.SIGHUP, "sigkill": signal.SIGKILL}
    # As a script started from a terminal has them (a background job or
    # nohup inherits SIGINT or SIGHUP ignored).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    os.kill(os.getpid(), signals[how])
    signal.pause()
    return 0


def killed(out):
    # Each step is 15 frames, each waiting the deadline for a dead service.
    env = make(mrldm_deadline_s=0.05)
    env.reset(seed=2)
    steps(env, 3)
    link = env.unwrapped.link
    first = link.service.proc.pid
    os.kill(first, signal.SIGKILL)
    link.service.proc.wait()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        info = steps(env, 2)
        during = dict(info["mrldm"]["counts"])
        alive = info["mrldm"]["service_alive"]
        env.reset(seed=2)
        info = steps(env, 5)
    result = {
        "during": during,
        "alive_during": alive,
        "warnings": [str(w.message) for w in caught],
        "after": info["mrldm"]["counts"],
        "restarts": info["mrldm"]["service_restarts"],
        "new_pid": env.unwrapped.link.service.proc.pid,
        "first_pid": first,
    }
    env.close()
    json.dump(result, open(out, "w"))


def two(out):
    a, b = make(), make()
    a.reset(seed=1)
    b.reset(seed=1)
    prefixes = [a.unwrapped.link.prefix, b.unwrapped.link.prefix]
    steps(a, 3)
    steps(b, 3)
    a.close()
    own = steps(b, 20)["mrldm"]["counts"]
    b.close()
    # One prefix on purpose: one service, stopped when the last closes.
    prefix = f"mrldm-lifecycle-shared-{os.getpid()}"
    c, d = make(mrldm_prefix=prefix), make(mrldm_prefix=prefix)
    c.reset(seed=1)
    d.reset(seed=1)
    same_service = c.unwrapped.link.service is d.unwrapped.link.service
    pid = c.unwrapped.link.service.proc.pid
    c.close()
    shared = steps(d, 20)["mrldm"]["counts"]
    d.close()
    json.dump(
        {"prefixes": prefixes, "own": own, "shared": shared, "same_service": same_service, "shared_pid": pid},
        open(out, "w"),
    )


def misuse(out):
    env = make()
    env.reset(seed=1)
    env.close()
    try:
        env.step(1)
        after_close = "no error"
    except RuntimeError as e:
        after_close = str(e)
    try:
        make(mrldm_prefix="a.b").reset(seed=1)
        bad_prefix = "no error"
    except Exception as e:  # ServiceError
        bad_prefix = f"{type(e).__name__}: {e}"
    json.dump({"after_close": after_close, "bad_prefix": bad_prefix}, open(out, "w"))


def collision(out):
    """Seed 6 with passive lags and highway-env's IDM ego: one lag braked
    beyond highway-env's limits and MOBIL moved it in front of another lag
    that saw it too late (two lags crashed before commands were clipped and
    lane changes shown from their start)."""
    import contextlib
    import io

    from mrldm_highway import bench

    config = {**bench.env_config("idm"), **bench.traffic_config("passive", None), "mrldm_deadline_s": 1.0}
    env = gymnasium.make("mrldm-merge-v0", config=config, disable_env_checker=True)
    with contextlib.redirect_stdout(io.StringIO()):
        e = bench.run_episode(env, "idm", "passive", 6, None)
    crashed_ids = [str(env.unwrapped.road.wire_id(v)) for v in env.unwrapped.road.vehicles if v.crashed]
    env.close()
    json.dump({"crashed": e.crashed, "collisions": e.collisions, "crashed_ids": crashed_ids}, open(out, "w"))


def main():
    mode = sys.argv[1]
    if mode == "exit":
        return exit_by(sys.argv[2], sys.argv[3])
    {"killed": killed, "two": two, "misuse": misuse, "collision": collision}[mode](sys.argv[2])
    return 0


if __name__ == "__main__":
    sys.exit(main())
