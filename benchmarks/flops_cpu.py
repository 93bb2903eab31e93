"""FLOPs per fish-substep of the fused kernel on the CPU, counted by executing it under
Valgrind (no GPU, no hardware counters needed).

    python benchmarks/flops_cpu.py                      # the paper's open-loop scene
    python benchmarks/flops_cpu.py --iterations 2       # + one more Newton step (its cost)
    python benchmarks/flops_cpu.py --no-water           # the water's share, by difference
    python benchmarks/flops_cpu.py --body rigid-pairs-proxy   # 10 plates, 10 hinges (rigid_pairs.py)

Method. The substep module is built for counting with LLVM's vectorisers off
(``-fno-vectorize -fno-slp-vectorize`` added to Warp's CPU flags), so every floating-point
operation is one scalar instruction, and for ``-target-cpu haswell`` (AVX2, FMA) in place of
``-march=native``. The kernel runs under ``valgrind --tool=callgrind
--dump-instr=yes``, which counts how often each machine instruction executed; the instructions
inside the kernel's code (its object file's ``.ltext``, located at run time from the launch
hook's address) are read from ``objdump -d`` of that object file and classified:
add / sub / mul = 1 FLOP, fused multiply-add = 2 (the convention of ``flops.py --ncu``:
fadd + fmul + 2 ffma), single and double precision apart; divisions, square roots and min /
max are counted apart, not as FLOPs (on the GPU they are MUFU sequences or FMNMX). Two launches
of ``S`` and ``2 S`` substeps are counted and differenced, so a launch's fixed cost (loading
and storing the plates) cancels: the figure is one substep of one fish, every fish at one
start. libm calls (the hinge angles' ``atan2f``) run outside the kernel's code and are
reported as calls, not FLOPs.

Needs ``valgrind`` and ``objdump`` (binutils); exits with one line if either is missing.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from collections import Counter

NO_VECTOR = "-fno-vectorize -fno-slp-vectorize"
TARGET = "-target-cpu haswell"
"""In place of Warp's ``-march=native``: Valgrind's virtual CPU reports other features than the
host, so a native build would be recompiled (for minutes) inside the counted process; AVX2 and
FMA, which Valgrind executes."""

LINE_TABLES = "-debug-info-kind=line-tables-only"
"""Added for ``--by-function``: line tables map each instruction to the generated source."""

# x86 floating-point arithmetic mnemonics (objdump's AT&T spelling, with or without the VEX v)
ARITH = {"add": "add", "sub": "add", "mul": "mul", "div": "div", "sqrt": "sqrt", "min": "minmax", "max": "minmax"}
FMA = re.compile(r"^v?f(n?)m(add|sub)(132|213|231)?(ss|sd|ps|pd)$")
PLAIN = re.compile(r"^v?(add|sub|mul|div|sqrt|min|max)(ss|sd|ps|pd)$")


LIBM = re.compile(r"^_*(atan2f|atanf|sinf|cosf|tanf|expf|logf|powf|acosf|asinf)(_|@|$)")
"""libm's single-precision functions, whose calls are reported (their FLOPs run outside the kernel)."""


def classify(mnemonic: str) -> tuple[str, str, int] | None:
    """(class, precision 's'/'d', 1 if scalar else 0) of an x86 floating-point arithmetic
    mnemonic, else None."""
    m = FMA.match(mnemonic)
    if m:
        kind = m.group(4)
        return "fma", kind[1], 1 if kind[0] == "s" else 0
    m = PLAIN.match(mnemonic)
    if m:
        kind = m.group(2)
        return ARITH[m.group(1)], kind[1], 1 if kind[0] == "s" else 0
    return None


def child(args: argparse.Namespace) -> None:
    """Run in the counted process: two launches, and where the kernel's code sits."""
    import warp as wp

    flags = (wp.config.cpu_compiler_flags or "").replace("-march=native", "").split()
    flags += [LINE_TABLES] if args.by_function else []
    wp.config.cpu_compiler_flags = " ".join([TARGET, *flags, NO_VECTOR])
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from common import batch_scene  # benchmarks/common.py

    import warpfish
    from warpfish.kernels.substep import simulate_fish
    from warpfish.simulate import OpenLoopRun
    from warpfish.warp_init import init_warp

    init_warp()
    scene = batch_scene()
    if args.no_water:
        scene = scene.replace("water", enabled=False)
    if args.iterations != scene.solver.iterations:
        scene = scene.replace("solver", iterations=args.iterations)
    if args.body == "fish":
        model = warpfish.build_model(scene, "cpu")
    else:
        from rigid_pairs import body_model  # benchmarks/rigid_pairs.py

        model = body_model(args.body, scene, "cpu")
    run = OpenLoopRun(model, scene, fish_count=args.fish)
    run.advance(args.substeps)  # the counted launch(es): S substeps, or S and S again
    if args.twice:
        run.advance(args.substeps)
    ex = next(e for e in simulate_fish.module.execs.values() if e is not None)
    hook = ex.get_kernel_hooks(simulate_fish).forward
    info = {"forward": ctypes.cast(hook, ctypes.c_void_p).value, "object": str(ex.binary_path)}
    with open(args.child, "w") as f:
        json.dump(info, f)


def object_code(path: str) -> tuple[dict[int, str], int, str]:
    """({offset in .ltext: mnemonic}, offset of the forward entry, its symbol) from objdump."""
    text = subprocess.run(["objdump", "-d", "--no-show-raw-insn", "-j", ".ltext", path], capture_output=True, text=True)
    if text.returncode:
        sys.exit(f"flops_cpu.py: objdump failed on {path}: {text.stderr.strip()}")
    insns, entry, name = {}, None, ""
    for line in text.stdout.splitlines():
        m = re.match(r"^([0-9a-f]+) <(\w+)>:", line)
        if m:
            if m.group(2).endswith("_cpu_forward"):
                entry, name = int(m.group(1), 16), m.group(2)
            continue
        m = re.match(r"^\s+([0-9a-f]+):\s+(\S+)", line)
        if m:
            insns[int(m.group(1), 16)] = m.group(2)
    if entry is None:
        sys.exit(f"flops_cpu.py: no *_cpu_forward symbol in {path}")
    return insns, entry, name


def callgrind_counts(path: str) -> tuple[Counter, Counter]:
    """(executions per instruction address, calls per callee name) from a callgrind file
    written with ``--dump-instr=yes --compress-pos=no --compress-strings=no``."""
    counts, calls = Counter(), Counter()
    skip_next = False
    callee = ""
    cost_column = 1  # after the position columns ("positions: instr line": 2)
    with open(path) as f:
        for line in f:
            if skip_next:  # the line after calls= is the call site's inclusive cost
                skip_next = False
                continue
            if line.startswith("positions:"):
                cost_column = len(line.split()) - 1
            elif line.startswith("cfn="):
                callee = line[4:].strip()
            elif line.startswith("calls="):
                calls[callee] += int(line[6:].split()[0])
                skip_next = True
            elif line.startswith("0x"):
                parts = line.split()
                if len(parts) > cost_column:
                    counts[int(parts[0], 16)] += int(parts[cost_column])
    return counts, calls


def counted(args: argparse.Namespace, substeps: int, twice: bool, tmp: str) -> tuple[Counter, Counter, dict]:
    info_path = os.path.join(tmp, f"info{int(twice)}.json")
    out = os.path.join(tmp, f"callgrind{int(twice)}.out")
    cmd = [sys.executable, os.path.abspath(__file__), "--child", info_path, "--fish", str(args.fish)]
    cmd += ["--substeps", str(substeps), "--iterations", str(args.iterations)]
    cmd += ["--no-water"] * args.no_water + ["--twice"] * twice + ["--by-function"] * args.by_function
    cmd += ["--body", args.body]
    vg = ["valgrind", "--tool=callgrind", "--dump-instr=yes", "--compress-pos=no", "--compress-strings=no"]
    vg += [f"--callgrind-out-file={out}"]
    done = subprocess.run(vg + cmd, capture_output=True, text=True)
    if done.returncode:
        sys.exit(f"flops_cpu.py: the counted run failed:\n{done.stderr[-2000:]}")
    with open(info_path) as f:
        info = json.load(f)
    counts, calls = callgrind_counts(out)
    return counts, calls, info


def flops_of(mnemonic: str) -> int:
    """FLOPs of one execution of a scalar instruction (0 for the rest)."""
    c = classify(mnemonic)
    if c is None or not c[2]:
        return 0
    return {"add": 1, "mul": 1, "fma": 2}.get(c[0], 0)


def by_function(path: str, counts: dict[int, float]) -> list[tuple[str, float]]:
    """[(generated function, FLOPs)] of ``counts`` (instruction offset in ``.ltext`` -> FLOPs),
    from the object file's line tables (``addr2line -i``): each instruction goes to the
    innermost inlined frame that lies in the module's generated ``.cpp`` (not in Warp's
    headers), so to the ``wp.func`` whose own source line computes it."""
    cpp = path.rsplit(".cpu", 1)[0] + ".cpp"
    starts = []  # (first line, name) of each generated function, in order
    with open(cpp) as f:
        for no, line in enumerate(f, 1):
            m = re.match(r"^static .*?(\w+)_\d+\($", line.rstrip())
            if m and not m.group(1).startswith("adj_"):
                starts.append((no, m.group(1)))
            elif re.match(r"^(template.*)?void \w+_cpu_kernel_forward", line):
                starts.append((no, "kernel body"))
    offsets = sorted(counts)
    cmd = ["addr2line", "-i", "-a", "-j", ".ltext", "-e", path]
    out = subprocess.run(cmd, input="\n".join(hex(o) for o in offsets), capture_output=True, text=True).stdout
    frames: dict[int, list[str]] = {}
    current = None
    for line in out.splitlines():
        if line.startswith("0x"):
            current = int(line, 16)
            frames[current] = []
        elif current is not None:
            frames[current].append(line)
    result: Counter = Counter()
    for offset, stack in frames.items():
        name = "?"
        for frame in stack:  # innermost first
            file, _, rest = frame.rpartition(":")
            if os.path.basename(file) == os.path.basename(cpp) and rest.split()[0].isdigit():
                no = int(rest.split()[0])
                name = next((fn for start, fn in reversed(starts) if start <= no), "?")
                break
        result[name] += counts.get(offset, 0.0)
    return sorted(result.items(), key=lambda kv: -kv[1])


def tally(counts: Counter, insns: dict[int, str], base: int) -> Counter:
    """FLOP classes executed inside the kernel's code."""
    t = Counter()
    for addr, n in counts.items():
        mnemonic = insns.get(addr - base)
        if mnemonic is None:
            continue
        c = classify(mnemonic)
        if c is None:
            continue
        kind, prec, scalar = c
        t[(kind, prec, scalar)] += n
    return t


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fish", type=int, default=4)
    p.add_argument("--substeps", type=int, default=50)
    p.add_argument("--iterations", type=int, default=1, help="Newton steps of the joint solve per substep")
    p.add_argument("--no-water", action="store_true", help="[water] enabled = false")
    p.add_argument(
        "--body",
        default="fish",
        choices=("fish", "rigid-pairs-proxy"),
        help="the paper's fish, or the cost proxy of rigid nose and tail pairs (benchmarks/rigid_pairs.py)",
    )
    p.add_argument(
        "--by-function", action="store_true", help="also the FLOPs of each wp.func (its own lines), from line tables"
    )
    p.add_argument("--child", help=argparse.SUPPRESS)
    p.add_argument("--twice", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        child(args)
        return
    for tool in ("valgrind", "objdump"):
        if shutil.which(tool) is None:
            sys.exit(f"flops_cpu.py: {tool} is not installed (apt-get install valgrind binutils)")
    # build the counting module natively first (compiling under Valgrind would take minutes)
    with tempfile.TemporaryDirectory() as tmp:
        warm = [sys.executable, os.path.abspath(__file__), "--child", os.path.join(tmp, "w.json")]
        warm += ["--fish", "1", "--substeps", "1", "--iterations", str(args.iterations)]
        warm += ["--no-water"] * args.no_water + ["--by-function"] * args.by_function + ["--body", args.body]
        if subprocess.run(warm).returncode:
            sys.exit("flops_cpu.py: building the counting module failed (its error is above)")
        one, calls1, info = counted(args, args.substeps, False, tmp)
        two, calls2, info2 = counted(args, args.substeps, True, tmp)
    insns, entry, name = object_code(info["object"])
    t1 = tally(one, insns, info["forward"] - entry)
    t2 = tally(two, insns, info2["forward"] - entry)
    n = args.fish * args.substeps
    per = {k: (t2[k] - t1[k]) / n for k in set(t1) | set(t2)}
    packed = sum(v for (kind, _, scalar), v in per.items() if not scalar and kind in ("add", "mul", "fma"))

    def get(kind: str, prec: str) -> float:
        return per.get((kind, prec, 1), 0.0)

    water = "water off" if args.no_water else "water on"
    body = "paper scene" if args.body == "fish" else "paper scene, rigid-pairs proxy body"
    print(f"{name}: {args.fish} fish x {args.substeps} substeps ({body}, every fish at one start, {water}, "
          f"{args.iterations} Newton step(s)), CPU build with {NO_VECTOR}")  # fmt: skip
    print("| per fish-substep | add/sub | mul | fma | FLOPs (add + mul + 2 fma) | div | sqrt | min/max |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for prec, label in (("s", "float32"), ("d", "float64")):
        flops = get("add", prec) + get("mul", prec) + 2 * get("fma", prec)
        ops = (get("add", prec), get("mul", prec), get("fma", prec), flops)
        rest = (get("div", prec), get("sqrt", prec), get("minmax", prec))
        print(
            f"| {label} | "
            + " | ".join(f"{v:,.0f}" for v in ops)
            + " | "
            + " | ".join(f"{v:,.1f}" for v in rest)
            + " |"
        )
    if packed:  # struct copies and the like that instcombine forms even with the vectorisers off
        print(f"(and {packed:,.0f} packed add / mul / fma instructions per fish-substep, not counted above)")
    libm = {k: (calls2[k] - calls1[k]) / n for k in calls2 if LIBM.match(k)}
    libm = {k: v for k, v in libm.items() if v > 0}
    if libm:
        print("libm calls per fish-substep: " + ", ".join(f"{k} {v:,.1f}" for k, v in sorted(libm.items())))
    if args.by_function:
        base1, base2 = info["forward"] - entry, info2["forward"] - entry
        per_offset = Counter()
        for counts, base, sign in ((two, base2, 1), (one, base1, -1)):
            for addr, k in counts.items():
                mnemonic = insns.get(addr - base)
                if mnemonic is not None and flops_of(mnemonic):
                    per_offset[addr - base] += sign * k * flops_of(mnemonic) / n
        rows = by_function(info["object"], per_offset)
        total = sum(v for _, v in rows)
        print("| wp.func (its own lines) | FLOPs per fish-substep | share |")
        print("| --- | ---: | ---: |")
        for fn, v in rows:
            if v >= 0.5:
                print(f"| {fn} | {v:,.0f} | {v / total:.1%} |")


if __name__ == "__main__":
    main()
