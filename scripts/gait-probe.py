"""Where an imitator's gait still differs from the expert's, and what its particles make of it.

    zoo demos --checkpoint RUN/last.safetensors --episodes 5 --out IMITATOR.safetensors
    zoo serve --checkpoints DIR --addr 127.0.0.1:8091        # DIR/<model>.safetensors is RUN's
    python3 scripts/gait-probe.py EXPERT_DEMOS IMITATOR.safetensors MODEL [URL] [VEL_INDEX]

Both files are zoo demonstrations (`zoo demos`); the imitator's are its deterministic episodes.
It prints, for each, the mean forward velocity (observation coordinate VEL_INDEX, default 8:
qvel[0] on Walker2d and HalfCheetah, whose observations start with qpos[1:]), the control
magnitude sum a^2, the share of action entries at the bounds (|a| >= 0.999) and the reward per
step (the episodes' returns over their pairs). Then the served predictive cost on each side's
pairs, and on edited pairs: the expert's actions pulled off the bounds, and each side's velocity
coordinate moved by the gap between the two. How much of the cost gap an edit closes says how
much the particles lean on that feature.
Standard library only.
"""

import array
import json
import random
import statistics as st
import sys
import urllib.error
import urllib.request

import safetensors_file


def load_demos(path):
    """The file's tensors as lists of rows."""
    header, body = safetensors_file.read(path)
    out = {}
    for name, t in header.items():
        if name == "__metadata__":
            continue
        if t["dtype"] != "F64":
            sys.exit(f"{path}: {name} is {t['dtype']}; zoo demonstrations are F64")
        a, b = t["data_offsets"]
        flat = array.array("d")
        flat.frombytes(body[a:b])
        width = t["shape"][1] if len(t["shape"]) == 2 else 1
        out[name] = [list(flat[i : i + width]) for i in range(0, len(flat), width)]
    return out


def mean_served_cost(url, model, obs, actions):
    """The mean over the pairs of the predictive cost (1/K) sum_k log D_k, asked in batches the
    server takes (at most 4096 rows)."""
    costs = []
    for i in range(0, len(obs), 2000):
        batch = {"model": model, "obs": obs[i : i + 2000], "actions": actions[i : i + 2000]}
        request = urllib.request.Request(f"{url}/cost", data=json.dumps(batch).encode())
        try:
            with urllib.request.urlopen(request) as reply:
                costs += json.load(reply)["cost"]
        except urllib.error.HTTPError as e:
            sys.exit(f"zoo serve refused /cost for {model} ({e.code}): {json.load(e).get('error')}")
    return st.mean(costs)


def gait(name, demos, vel):
    obs, actions = demos["obs"], demos["actions"]
    entries = [x for row in actions for x in row]
    print(
        f"{name:>9}: {len(obs)} pairs, velocity {st.mean(o[vel] for o in obs):.3f}, "
        f"sum a^2 {st.mean(sum(x * x for x in a) for a in actions):.3f}, "
        f"at the bounds {sum(abs(x) >= 0.999 for x in entries) / len(entries):.3f}, "
        f"reward per step {sum(r[0] for r in demos['episode_returns']) / len(obs):.3f}"
    )


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    expert, imitator, model = load_demos(sys.argv[1]), load_demos(sys.argv[2]), sys.argv[3]
    url = sys.argv[4] if len(sys.argv) > 4 else "http://127.0.0.1:8091"
    vel = int(sys.argv[5]) if len(sys.argv) > 5 else 8
    gait("expert", expert, vel)
    gait("imitator", imitator, vel)

    # As many expert pairs as the imitator has, drawn without replacement: both means weigh alike.
    random.seed(0)
    rows = random.sample(range(len(expert["obs"])), min(len(expert["obs"]), len(imitator["obs"])))
    eo, ea = [expert["obs"][i] for i in rows], [expert["actions"][i] for i in rows]
    io, ia = imitator["obs"], imitator["actions"]
    dv = st.mean(o[vel] for o in eo) - st.mean(o[vel] for o in io)

    def moved(obs, by):
        return [o[:vel] + [o[vel] + by] + o[vel + 1 :] for o in obs]

    def cost(obs, actions):
        return mean_served_cost(url, model, obs, actions)

    ce, ci = cost(eo, ea), cost(io, ia)
    print(f"cost: expert {ce:.3f}, imitator {ci:.3f} (gap {ci - ce:.3f}); each edit closes:")
    pulled_in = [[min(max(x, -0.95), 0.95) for x in a] for a in ea]
    edits = [
        ("expert actions x0.95", cost(eo, [[0.95 * x for x in a] for a in ea]), ce),
        ("expert actions clipped to 0.95", cost(eo, pulled_in), ce),
        (f"imitator velocity {dv:+.3f}", cost(moved(io, dv), ia), ci),
        (f"expert velocity {-dv:+.3f}", cost(moved(eo, -dv), ea), ce),
    ]
    for name, edited, before in edits:
        print(f"  {name:>32}: {edited:.3f} ({abs(edited - before) / abs(ci - ce):.0%})")


if __name__ == "__main__":
    main()
