"""FLOPs per fish-substep of the fused kernel, counted by Nsight Compute, and the fraction of
the GPU's fp32 peak that a measured rate reaches.

    python benchmarks/flops.py --ncu            # runs itself under ncu and prints the count
    python benchmarks/flops.py --rate 2.0e8     # + fraction of peak at that fish-substeps/s
    python benchmarks/flops.py --ncu --sections # + Nsight Compute's launch, occupancy, memory
                                                #   and warp-stall sections for the same launch
    python benchmarks/flops.py --ptx            # no GPU needed: the kernel's sm_90 PTX and cubin:
                                                #   local-memory frame, registers, SASS mix

One launch of ``simulate_fish`` (``--fish`` fish x ``--substeps`` substeps of the paper's
open-loop scene) is profiled with the SASS instruction counters
``smsp__sass_thread_inst_executed_op_{fadd,fmul,ffma}_pred_on.sum``; FLOPs = fadd + fmul +
2 ffma (the special-function unit's sqrt / rcp / sin are counted apart, as XU-pipe instructions,
not FLOPs). The fp32 peak is 2 x cores x clock: for the H100 SXM5, 2 x 16,896 x 1.98 GHz =
66.9 TFLOP/s (boost clock).
"""

from __future__ import annotations

import argparse
import csv
import glob
import io
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile

METRICS = {
    "fadd": "smsp__sass_thread_inst_executed_op_fadd_pred_on.sum",
    "fmul": "smsp__sass_thread_inst_executed_op_fmul_pred_on.sum",
    "ffma": "smsp__sass_thread_inst_executed_op_ffma_pred_on.sum",
    # MUFU and conversions; not yet run (ncu on 2026-12-21 had no smsp__sass_inst_executed_op_mufu)
    "xu": "smsp__inst_executed_pipe_xu.sum",
}
PEAK_FP32 = {"H100": 66.9e12, "H200": 66.9e12}


def cubin_resources(cubin: bytes, kernel: str = "simulate_fish") -> dict[str, int]:
    """Registers per thread and stack frame (bytes per thread) of the cubin's forward kernel
    ``kernel`` (the symbol that names it and ends ``_cuda_kernel_forward``), from its ``.nv.info`` attributes
    (EIATTR_REGCOUNT 0x2f, EIATTR_FRAME_SIZE 0x11: records of ``format 0x04, attribute, u16
    size, u32 symbol, u32 value``), the figures ``ptxas -v`` prints."""
    shoff = struct.unpack_from("<Q", cubin, 0x28)[0]
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", cubin, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", cubin, shoff + i * shentsize) for i in range(shnum)]

    def name_at(table: int, offset: int) -> bytes:
        return cubin[table + offset : cubin.index(b"\0", table + offset)]

    by_name = {name_at(sections[shstrndx][4], sec[0]): sec for sec in sections}
    symtab, strtab = by_name[b".symtab"], by_name[b".strtab"]
    symbols = [
        name_at(strtab[4], struct.unpack_from("<I", cubin, symtab[4] + i * 24)[0]) for i in range(symtab[5] // 24)
    ]
    found: dict[int, dict[int, int]] = {}
    pos, end = by_name[b".nv.info"][4], by_name[b".nv.info"][4] + by_name[b".nv.info"][5]
    while pos < end:
        fmt, attr = cubin[pos], cubin[pos + 1]
        pos += 2
        if fmt == 0x04:  # EIFMT_SVAL: u16 size, then the value
            size = struct.unpack_from("<H", cubin, pos)[0]
            if size == 8:
                symbol, value = struct.unpack_from("<II", cubin, pos + 2)
                found.setdefault(attr, {})[symbol] = value
            pos += 2 + size
        elif fmt in (0x01, 0x02, 0x03):  # no value, a byte, a u16: two bytes either way
            pos += 2
        else:
            break
    name = kernel.encode()
    (k,) = (i for i in found[0x2F] if symbols[i].endswith(b"_cuda_kernel_forward") and name in symbols[i])
    return {"registers": found[0x2F][k], "frame": found[0x11][k]}


def sass_histogram(cubin_path: str) -> dict[str, int] | None:
    """Static SASS instruction counts by opcode (the part before the first '.'), from
    ``nvdisasm`` (on PATH, or the ``nvidia-cuda-nvdisasm`` wheel of the ``bench`` extra);
    None where it is not installed."""
    tool = shutil.which("nvdisasm")
    if tool is None:
        try:
            import nvidia  # the wheels' namespace package (nvidia/cu13/bin/nvdisasm)
        except ImportError:
            return None
        tools = sorted(t for p in nvidia.__path__ for t in glob.glob(os.path.join(p, "cu*", "bin", "nvdisasm")))
        if not tools:
            return None
        tool = tools[-1]
    out = subprocess.run([tool, "-c", cubin_path], capture_output=True, text=True, check=True).stdout
    counts: dict[str, int] = {}
    for m in re.finditer(r"/\*[0-9a-f]{4,}\*/\s+(?:@!?U?P[0-9T]\s+)?([A-Z][A-Z0-9_]*)", out):
        counts[m.group(1)] = counts.get(m.group(1), 0) + 1
    return counts


def occupancy(registers: int) -> float:
    """Fraction of an sm_90 SM's 2,048 thread slots that a kernel with ``registers`` per thread
    can fill (65,536 registers per SM, allocated per warp in units of 256, 64 warps at most)."""
    per_warp = -(-registers * 32 // 256) * 256
    return min(65536 // per_warp, 64) / 64


def ptx_report(max_registers: list[int], arch: int = 90) -> None:
    """Compile the substep kernel for ``sm_<arch>`` with Warp's NVRTC (no driver needed) and
    print, from the PTX, its local-memory frame, local loads/stores (static instruction counts:
    the arrays a run-time index keeps out of registers) and block barriers; from the cubin
    (the code a GPU runs where Warp loads NVRTC's cubin, as it does on a driver older than its
    bundled toolkit), registers per thread, the stack frame and the occupancy the registers
    allow; and, with ``nvdisasm``, the SASS's static instruction mix. ``max_registers``: the
    register-bound variants to report (0: the kernel as ptxas builds it)."""
    import warp as wp

    from warpfish.kernels.substep import simulate_fish_kernel
    from warpfish.warp_init import init_warp

    init_warp()
    name = "simulate_fish"
    for bound in max_registers:
        module = simulate_fish_kernel(bound or None).module
        with tempfile.TemporaryDirectory() as tmp:
            (path,) = wp.compile_aot_module(module, arch=arch, use_ptx=True, module_dir=tmp)
            ptx = path.read_text()
            (cubin_path,) = wp.compile_aot_module(module, arch=arch, use_ptx=False, module_dir=tmp)
            res = cubin_resources(cubin_path.read_bytes())
            mix = sass_histogram(str(cubin_path))
        if ptx.count(".entry") != 1:  # each module holds its kernel alone
            sys.exit(f"expected one kernel in {path.name}, found {ptx.count('.entry')}")
        label = f"{name} (max_registers {bound})" if bound else name
        if not bound:
            frame = re.search(r"__local_depot\d+\[(\d+)\]", ptx)
            print(f"{label}, sm_{arch} PTX (Warp {wp.__version__}): local-memory frame "
                  f"{int(frame.group(1)) if frame else 0:,} bytes per thread, {ptx.count('ld.local'):,} ld.local and "
                  f"{ptx.count('st.local'):,} st.local instructions, {ptx.count('bar.sync'):,} bar.sync")  # fmt: skip
        print(f"{label}, sm_{arch} cubin: {res['registers']} registers per thread (occupancy at most "
              f"{occupancy(res['registers']):.1%}), stack frame {res['frame']:,} bytes per thread")  # fmt: skip
        if mix is None:
            print("(no nvdisasm: `pip install nvidia-cuda-nvdisasm` for the SASS instruction mix)")
            continue
        groups = {
            "local LDL / STL": ("LDL", "STL"),
            "generic LD / ST": ("LD", "ST"),
            "global LDG / STG": ("LDG", "STG"),
            "FFMA / FMUL / FADD": ("FFMA", "FMUL", "FADD"),
            "MUFU": ("MUFU",),
            "CALL": ("CALL",),
        }
        cells = ", ".join(f"{what} {' / '.join(f'{mix.get(op, 0):,}' for op in ops)}" for what, ops in groups.items())
        print(f"{label}, SASS static instructions: {sum(mix.values()):,} in all; {cells}")


def run_kernel(fish: int, substeps: int, block_dim: int | None = None, max_blocks: int = 0) -> None:
    import warp as wp
    from common import batch_scene  # benchmarks/common.py

    import warpfish
    from warpfish.simulate import OpenLoopRun
    from warpfish.solver import JointLoopSolver
    from warpfish.warp_init import init_warp

    init_warp()
    scene = batch_scene()
    model = warpfish.build_model(scene, "cuda:0")
    run = OpenLoopRun(model, scene, fish_count=fish, use_graph=False)
    run.solver = JointLoopSolver.from_section(model, scene.solver, block_dim=block_dim, max_blocks=max_blocks)
    run.advance(substeps)  # compile + warm
    wp.synchronize()
    run.advance(substeps)  # the profiled launch (ncu --launch-skip 1)
    wp.synchronize()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fish", type=int, default=4096)
    p.add_argument("--substeps", type=int, default=100)
    p.add_argument("--ncu", action="store_true", help="profile under Nsight Compute and print the counts")
    p.add_argument("--rate", type=float, default=None, help="a measured fish-substeps/s, for the fraction of peak")
    p.add_argument("--gpu", default="H100", choices=sorted(PEAK_FP32))
    p.add_argument("--sections", action="store_true", help="with --ncu: also print ncu's profile sections")
    p.add_argument("--block-dim", type=int, default=None, help="CUDA threads per block (default: Warp's)")
    p.add_argument("--max-blocks", type=int, default=0, help="CUDA blocks (default 0: one thread per fish)")
    p.add_argument("--ptx", action="store_true", help="print the kernels' local-memory use from their PTX (no GPU)")
    p.add_argument(
        "--max-registers", type=int, nargs="+", default=[0], help="with --ptx: register bounds (0: ptxas's choice)"
    )
    args = p.parse_args()
    if args.ptx:
        ptx_report(args.max_registers)
        return
    if not args.ncu:
        run_kernel(args.fish, args.substeps, args.block_dim, args.max_blocks)
        return
    found = sorted(glob.glob("/opt/nvidia/nsight-compute/*/ncu") + glob.glob("/usr/local/cuda*/bin/ncu"))
    ncu = shutil.which("ncu") or (found[-1] if found else "ncu")
    target = [sys.executable, __file__, "--fish", str(args.fish), "--substeps", str(args.substeps)]
    if args.block_dim:
        target += ["--block-dim", str(args.block_dim)]
    if args.max_blocks:
        target += ["--max-blocks", str(args.max_blocks)]
    select = ["--clock-control", "none", "--kernel-name", "regex:simulate_fish", "--launch-skip", "1",
              "--launch-count", "1"]  # fmt: skip
    cmd = [ncu, *select, "--metrics", ",".join(METRICS.values()), "--csv", "--page", "raw", *target]
    out = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ))
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith('"')]
    if not lines:
        sys.exit(f"ncu gave no rows:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}")
    rows = list(csv.DictReader(io.StringIO("\n".join(lines))))
    row = rows[-1]
    missing = [m for m in METRICS.values() if m not in row]
    if missing:  # ncu names a metric it cannot collect as no column at all
        print(f"(ncu gave no column for {', '.join(missing)}; columns: {', '.join(sorted(row))[:2000]})")
    counts = {k: float(str(row.get(m, "nan")).replace(",", "")) for k, m in METRICS.items()}
    n = args.fish * args.substeps
    flops = (counts["fadd"] + counts["fmul"] + 2 * counts["ffma"]) / n
    print(f"{args.fish} fish x {args.substeps} substeps (paper scene, one Newton step):")
    print("| per fish-substep | fadd | fmul | ffma | FLOPs (fadd + fmul + 2 ffma) | XU instructions (warp) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    print(f"| count | {counts['fadd'] / n:,.0f} | {counts['fmul'] / n:,.0f} | {counts['ffma'] / n:,.0f} | "
          f"{flops:,.0f} | {counts['xu'] / n:,.1f} |")  # fmt: skip
    peak = PEAK_FP32[args.gpu]
    print(f"1e9 fish-substeps/s would need {flops * 1e9 / 1e12:,.1f} TFLOP/s ({flops * 1e9 / peak:.0%} of the "
          f"{args.gpu} fp32 peak, {peak / 1e12:.1f} TFLOP/s)")  # fmt: skip
    if args.rate:
        print(f"at {args.rate:,.0f} fish-substeps/s: {flops * args.rate / 1e12:.2f} TFLOP/s = "
              f"{flops * args.rate / peak:.1%} of peak")  # fmt: skip
    if args.sections:
        names = ["LaunchStats", "Occupancy", "SpeedOfLight", "MemoryWorkloadAnalysis", "WarpStateStats"]
        cmd = [ncu, *select, *(a for n in names for a in ("--section", n)), "--page", "details", *target]
        out = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ))
        print("\n".join(ln for ln in out.stdout.splitlines() if not ln.startswith("==PROF==")) or out.stderr[-3000:])


if __name__ == "__main__":
    main()
