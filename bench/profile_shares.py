#!/usr/bin/env python3
"""Where the threads of a `pgvl bench train` run spend their samples, from a `perf script` dump.

    perf record -F 700 --call-graph dwarf,32768 -o perf.data -- \
        target/release/pgvl --threads 2 bench train --data DIR --steps 2500 --model visuomotor
    perf script -i perf.data -F tid,ip,sym,dso > perf.txt
    python3 bench/profile_shares.py perf.txt

The training thread is the one whose stacks pass through `time_steps` (or, where the compiler
inlined it, `bench_pools` or `bench_train`, the functions that call it). Its samples are split into
those inside one of rayon's parallel iterators, working or waiting (a leaf in rayon's idle loop or
the scheduler), and the serial rest, with the serial rest's most frequent pgvl or burn functions.
Every other thread's samples are split into work and idle spinning (rayon's `wait_until_cold` or
the scheduler near the leaf). Time a thread sleeps is not sampled.
"""
import collections
import re
import sys

MARKERS = ("bench::time_steps", "bench::bench_pools", "bench::bench_train")
WAIT = ("sched_yield", "schedule", "steal", "find_work", "futex", "wait_until_cold", "do_syscall")


def clean(frame):
    return re.sub(r"\(/.*\)", "", re.sub(r"^[0-9a-f]+ ", "", frame.strip())).strip()


def main(path):
    shares = collections.Counter()
    serial = collections.Counter()
    per_thread = collections.Counter()
    for block in open(path).read().split("\n\n"):
        lines = block.strip().split("\n")
        if len(lines) < 2:
            continue
        tid, frames = lines[0].strip(), [clean(f) for f in lines[1:]]
        steps = [i for i, f in enumerate(frames) if any(m in f for m in MARKERS)]
        near_leaf = " ".join(frames[:6])
        idle = any(w in near_leaf for w in WAIT)
        if steps:
            inner = frames[: steps[0]]
            per_thread["training"] += 1
            if any("rayon::iter" in f for f in inner):
                shares["training: parallel, waiting" if idle else "training: parallel, working"] += 1
            else:
                shares["training: serial"] += 1
                named = [f for f in inner if ("pgvl_learn" in f or "burn" in f) and "closure" not in f]
                serial[(named or inner or ["?"])[0][:100]] += 1
        elif "rayon_core" in " ".join(frames):
            per_thread["other"] += 1
            shares["other threads: idle" if idle and "execute" not in near_leaf else "other threads: working"] += 1
    for key in sorted(shares):
        who = "training" if key.startswith("training") else "other"
        print(f"{key}: {100 * shares[key] / max(per_thread[who], 1):.1f} % of {per_thread[who]} samples")
    print("\nserial samples of the training thread, by function:")
    for name, n in serial.most_common(15):
        print(f"{n:6d}  {name}")


if __name__ == "__main__":
    main(sys.argv[1])
