"""Serial vs Ray measurement of docs/scaling.md section 4: wall and CPU time (the whole process tree, from /proc).

    .venv/bin/python agents/ray_scaling.py overhead          # 40 one-episode tasks of pwm-tuned
    .venv/bin/python agents/ray_scaling.py optimal 4 1       # 4 randomized optimal episodes of 1 cycle
"""
import json, os, sys, time
from pathlib import Path

from sma_grip_env import distributed as dist, evaluation as ev
from sma_grip_env.controllers import make_controller


def tree_cpu(root=None):
    root = root or os.getpid()
    tck = os.sysconf("SC_CLK_TCK")
    procs = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                s = (d / "stat").read_text()
            except OSError:
                continue
            rest = s[s.rindex(")") + 2:].split()
            procs[int(d.name)] = (int(rest[1]), (int(rest[11]) + int(rest[12])) / tck)
    keep, grow = {root}, True
    while grow:
        grow = False
        for p, (pp, _) in procs.items():
            if pp in keep and p not in keep:
                keep.add(p)
                grow = True
    return sum(procs[p][1] for p in keep if p in procs), len(keep)


def js(runs):
    return json.dumps(ev._json_clean({n: ev.summarize(r) for n, r in runs.items()}), indent=2)


def measure(name, episodes, kw, ept=None, batch=1, cpus=2):
    c0, w0 = time.process_time(), time.time()
    serial = {name: ev.run_episodes(make_controller(name), episodes=episodes, seed=0, env_kwargs=kw, batch=batch,
                                    name=name, record_trace=False)}
    ws, cs = time.time() - w0, time.process_time() - c0
    import ray
    w0 = time.time()
    dist.init_ray(None, cpus)
    w_init = time.time() - w0
    t0, n0 = tree_cpu()
    w0 = time.time()
    st = {}
    on_ray = dist.evaluate({name: make_controller(name)}, episodes=episodes, seed=0, env_kwargs=kw, batch=batch,
                           episodes_per_task=ept, record_trace=False, stats=st)
    wr = time.time() - w0
    t1, n1 = tree_cpu()
    ray.shutdown()
    same = js(on_ray) == js(serial)
    out = dict(controller=name, episodes=episodes, env=kw, serial_wall_s=round(ws, 2), serial_cpu_s=round(cs, 2),
               ray_init_wall_s=round(w_init, 2), ray_wall_s=round(wr, 2), ray_tree_cpu_s=round(t1 - t0, 2),
               ray_processes=n1, tasks=st.get("tasks"), identical_json=same,
               load=open("/proc/loadavg").read().split()[:3])
    print(json.dumps(out), flush=True)
    return out


if __name__ == "__main__":
    which = sys.argv[1]
    if which == "overhead":
        measure("pwm-tuned", 40, ev.env_kwargs_for("default", True, 1, max_episode_s=2.0), ept=1)
    elif which == "optimal":
        measure("optimal", int(sys.argv[2]), ev.env_kwargs_for("default", True, int(sys.argv[3])))
