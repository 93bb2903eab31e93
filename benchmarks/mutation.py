"""Mutation testing of the physics kernels and the figures' Python: which one-line breaks the
test suite lets through (issue 33). Runs cosmic-ray (``pip install ".[bench]"``) over a copy of
this checkout, one session per module with the tests that guard it:

    nice -n 10 python benchmarks/mutation.py                       # every group below
    nice -n 10 python benchmarks/mutation.py muscles hinges        # some of them
    python benchmarks/mutation.py --report                         # the last run's counts and survivors
    nice -n 10 python benchmarks/mutation.py --survivors-of OLD    # only the mutants that survived in OLD
    nice -n 10 python benchmarks/mutation.py --breaks [NAME ...]   # the named breaks below, and what fails

The checkout's files (tracked, and untracked ones git does not ignore: new tests count) are
copied to ``--work``/src (default ``/tmp/warpfish-mutation``), where cosmic-ray rewrites one
operator of one line at a time and runs the group's tests (``pytest -x``, Warp's kernel cache
in ``--work``/warpcache, so that a mutated kernel module is compiled there and the user's
cache is left alone; a kernel mutant costs one compile of its module, ~5 s on this
workplace's CPU). The session databases stay in ``--work``; ``--report`` prints, per group,
the mutants killed, those killed only because Warp could not compile them, those that timed
out, and every survivor's diff (also written to ``--work``/GROUP.survivors.txt), which
benchmarks/NOTES.md triages.

Operators (:data:`OPERATORS`): the arithmetic swaps a physics formula can suffer (+ <-> -,
* <-> /, * -> +, + -> *, - -> *, / -> +), the comparison swaps (< <-> <=, > <-> >=, < <-> >,
<= <-> >=, == <-> !=), a dropped minus sign, each number moved by +-1, a loop that never runs,
True <-> False, and <-> or, an added ``not``. Left out: the bit, shift, power, modulo and
floor-division swaps (on float32 kernels they only fail Warp's type check, and in the host
code they repeat the arithmetic swaps), identity tests (``is``), variable swaps and removed
decorators (a ``wp.func`` without its decorator cannot compile).

Groups (:data:`GROUPS`): the modules whose physics the issue found unguarded (the muscles, the
hinges, the water, the loads and the predict step, the eye) and the host code of two of its
breaks (the swimming kinematics' muscle work, the strategies). Left out, each for its cost on a
2-core CPU shared with other work: ``kernels/joints.py`` and ``kernels/rigid.py`` (~1,750
mutants; the joint solve is checked against a dense float64 reference of its Newton step and
by energy and momentum), ``kernels/brain.py`` (400; the network is checked against an
independent numpy forward pass for every layer kind), ``warpfish/heldout.py`` and
``warpfish/baselines.py`` (~200, whose tests are evolutions and held-out evaluations of tens of
seconds each); ``hydrodynamics`` takes no number mutants (its numbers are the 0.0 of its sums
and the 1.0 of its reciprocals).

``--breaks`` applies instead each of :data:`BREAKS`, one at a time: the breaks issue 33 found
every test letting through, and every physical constant of the scene zeroed and doubled where
it enters (in the kernel, or on its way from the scene to the model), and prints the tests each
one fails (``--work``/breaks.txt); a break that fails none is marked SURVIVES.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

OPERATORS = (
    r"core/(ReplaceBinaryOperator_(Add_Sub|Sub_Add|Mul_Div|Div_Mul|Mul_Add|Add_Mul|Sub_Mul|Div_Add)"
    r"|ReplaceComparisonOperator_(Lt_LtE|LtE_Lt|Gt_GtE|GtE_Gt|Lt_Gt|Gt_Lt|LtE_GtE|GtE_LtE|Eq_NotEq|NotEq_Eq)"
    r"|ReplaceUnaryOperator_USub_UAdd|NumberReplacer|ZeroIterationForLoop"
    r"|ReplaceTrueWithFalse|ReplaceFalseWithTrue|ReplaceAndWithOr|ReplaceOrWithAnd|AddNot)$"
)
"""The operators kept (a regular expression over cosmic-ray's operator names)."""

NOT_REGISTER = "not register_bound"  # test_body's NVRTC build of the kernel for sm_90: 18 s, and no physics


@dataclass(frozen=True)
class Group:
    """A module mutated, the test files (``tests/...``) that guard it, ``-k`` expression, and
    the operators skipped on top of :data:`OPERATORS`' (a regular expression, or '')."""

    module: str
    tests: tuple[str, ...]
    select: str = ""
    skip: str = ""


GROUPS = {
    "muscles": Group(
        "kernels/muscles.py",
        ("test_constants.py", "test_body.py", "test_stability.py", "test_accuracy.py", "test_kinematics.py"),
        NOT_REGISTER,
    ),
    "hinges": Group(
        "kernels/hinges.py",
        ("test_constants.py", "test_body.py", "test_joint_loop.py", "test_accuracy.py", "test_brain.py"),
        NOT_REGISTER,
    ),
    "water": Group(
        "kernels/hydrodynamics.py",
        ("test_constants.py", "test_water.py", "test_added_mass.py"),
        skip=r"core/NumberReplacer",
    ),
    "loads": Group(
        "kernels/integrate.py",
        (
            "test_constants.py",
            "test_water.py",
            "test_added_mass.py",
            "test_body.py",
            "test_stability.py",
            "test_accuracy.py",
        ),
        NOT_REGISTER,
    ),  # fmt: skip
    "sensor": Group("kernels/sensor.py", ("test_brain.py", "test_lights.py")),
    "kinematics": Group("warpfish/kinematics.py", ("test_kinematics.py", "test_trajectory.py")),
    "strategies": Group("warpfish/strategies.py", ("test_strategies.py",)),
}


PHYSICS = ("test_constants.py", "test_water.py", "test_added_mass.py", "test_body.py", "test_stability.py",
           "test_accuracy.py", "test_joint_loop.py", "test_kinematics.py")  # fmt: skip
EYE = ("test_brain.py", "test_lights.py")


@dataclass(frozen=True)
class Break:
    """``old`` (which must occur once in ``path``) replaced by ``new``, and the test files run."""

    path: str
    old: str
    new: str
    tests: tuple[str, ...] = PHYSICS
    select: str = NOT_REGISTER


def _scaled(path: str, old: str, scaled: str, tests: tuple[str, ...] = PHYSICS) -> dict[str, Break]:
    """``old`` with ``scaled`` (a format string of one ``{}``) at 0.0 and at 2.0: two breaks."""
    return {f"x{f:g}": Break(path, old, old.replace(scaled, f"({f} * {scaled})"), tests) for f in (0.0, 2.0)}


def _breaks() -> dict[str, Break]:
    out = {
        # issue 33's breaks that every test let through
        "issue: muscle damping 0 (kernel)": Break(
            "kernels/muscles.py", "+ damping * wp.dot(vb - va, n)", "+ 0.0 * damping * wp.dot(vb - va, n)"
        ),
        "issue: sensor noise x10 (kernel)": Break(
            "kernels/brain.py", "value + noise * wp.randn(rng)", "value + 10.0 * noise * wp.randn(rng)", EYE, ""
        ),
        "issue: muscle work over its negative part": Break(
            "warpfish/kinematics.py",
            "np.maximum(0.0, -tension * dl)",
            "np.maximum(0.0, tension * dl)",
            ("test_kinematics.py", "test_trajectory.py"),
            "",
        ),  # fmt: skip
        "issue: GA ask() pure random sampling": Break(
            "warpfish/strategies.py", "if len(self.parents) == 0:", "if True:", ("test_strategies.py",), ""
        ),
        "GA tournament blind to fitness": Break(
            "warpfish/strategies.py",
            "cand[np.arange(k), np.argmax(f[cand], axis=1)]",
            "cand[:, 0]",
            ("test_strategies.py",),
            "",
        ),  # fmt: skip
        "issue: hinge damping 0 (kernel)": Break("kernels/hinges.py", "+ damping * rate))", "+ 0.0 * damping * rate))"),
    }
    constants = {
        "muscle stiffness (kernel)": ("kernels/muscles.py", "stiffness * (length - rest_length)", "stiffness"),
        "muscle damping (kernel)": ("kernels/muscles.py", "damping * wp.dot(vb - va, n)", "damping"),
        "muscle stiffness (scene -> model)": (
            "warpfish/fish.py", "ks, cs = mu.stiffness, mu.damping", "mu.stiffness"),
        "muscle damping (scene -> model)": ("warpfish/fish.py", "ks, cs = mu.stiffness, mu.damping", "mu.damping"),
        "hinge stiffness (kernel)": ("kernels/hinges.py", "-(stiffness * theta", "stiffness"),
        "hinge damping (kernel)": ("kernels/hinges.py", "damping * rate))", "damping"),
        "hinge stiffness (scene -> model)": ("warpfish/fish.py", "k, c = jt.hinge_stiffness, jt.hinge_damping",
                                             "jt.hinge_stiffness"),
        "hinge damping (scene -> model)": ("warpfish/fish.py", "k, c = jt.hinge_stiffness, jt.hinge_damping",
                                           "jt.hinge_damping"),
        "plate density (builder)": ("warpfish/builder.py", "mesh.density = self.density", "self.density"),
        "plate density (scene -> model)": ("warpfish/fish.py", 'pl["size"], b.plate_density, pl["pos"]',
                                           "b.plate_density"),
        "water density, drag and friction (model)": ("warpfish/model.py", "half_rho = 0.5 * float(self.water_density)",
                                                     "float(self.water_density)"),
        "water density, buoyancy (kernel)": ("kernels/integrate.py", "m.plate_volume[i], m.water_density, m.gravity",
                                             "m.water_density"),
        "drag coefficient (model)": ("warpfish/model.py", "half_rho * float(self.water_drag_coefficient) * area",
                                     "float(self.water_drag_coefficient)"),
        "friction coefficient (model)": ("warpfish/model.py", "half_rho * float(self.water_friction_coefficient)",
                                         "float(self.water_friction_coefficient)"),
        "added-mass coefficient (builder)": ("warpfish/builder.py", "c = w.added_mass_coefficient * w.density",
                                             "w.added_mass_coefficient"),
        "gravity (builder)": ("warpfish/builder.py", "gravity=tuple(float(g) for g in self.gravity),", "float(g)"),
        "gravity on the plates' weight (kernel)": ("kernels/integrate.py", "fi = m.gravity * m.plate_mass[i]",
                                                   "m.gravity"),
        "sensor noise (kernel)": ("kernels/brain.py", "value + noise * wp.randn(rng)", "noise", EYE),
        "sensor field of view (kernel)": ("kernels/sensor.py", "if off_axis <= 0.5 * field_of_view:", "field_of_view",
                                          EYE),
        "sensor distance scale (kernel)": ("kernels/brain.py", "seen * dist / distance_scale", "distance_scale", EYE),
        "sensor falloff (kernel)": ("kernels/sensor.py", "r = dist / falloff", "falloff", EYE),
        "eye offset (kernel)": ("kernels/brain.py", "eye = nose - heading * sensor.eye_offset", "sensor.eye_offset",
                                EYE),
        "brain amplitude (kernel)": ("kernels/brain.py", "(1.0 + net.amplitude * m.muscle_sign[mu] * u)",
                                     "net.amplitude", EYE),
    }  # fmt: skip
    for name, (path, old, scaled, *tests) in constants.items():
        for tag, b in _scaled(path, old, scaled, *tests).items():
            if b.tests is EYE:
                b = Break(b.path, b.old, b.new, b.tests, "")
            out[f"{name} {tag}"] = b
    for f in (0.0, 2.0):  # the current is a tuple: its components scaled
        out[f"current (builder) x{f:g}"] = Break(
            "warpfish/builder.py", "water_current=w.current,", f"water_current=tuple({f} * c for c in w.current),"
        )
    return out


BREAKS = _breaks()
"""Name -> :class:`Break`: issue 33's five, and every constant of the scene at 0 and at 2 times."""


def _tests_in(output: str, kind: str) -> list[str]:
    """The tests pytest's short summary (``-rfE``) lists as ``kind`` (FAILED or ERROR)."""
    return sorted({ln.split()[1].split("::", 1)[-1] for ln in output.splitlines() if ln.startswith(kind + " ")})


def run_breaks(names: list[str], work: Path) -> int:
    """Apply each break to a copy of the checkout, run its tests, restore; print and write
    (``work``/breaks.txt) the tests each fails. Returns the number that fail none."""
    src = work / "breaks-src"
    copy_checkout(src)
    survived = 0
    lines = []
    for name in names:
        b = BREAKS[name]
        path = src / b.path
        original = path.read_text()
        assert original.count(b.old) == 1, f"{name}: {b.old!r} occurs {original.count(b.old)} times in {b.path}"
        path.write_text(original.replace(b.old, b.new))
        try:
            tests = [f"tests/{t}" for t in b.tests if (src / "tests" / t).exists()]
            select = ["-k", b.select] if b.select else []
            cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--tb=no", "-rfE", *select, *tests]
            env = {**os.environ, "PYTHONPATH": str(src), "WARP_CACHE_PATH": str(work / "warpcache"),
                   "PYTHONDONTWRITEBYTECODE": "1"}  # fmt: skip
            done = subprocess.run(cmd, cwd=src, env=env, capture_output=True, text=True)
        finally:
            path.write_text(original)
        failed, errors = _tests_in(done.stdout, "FAILED"), _tests_in(done.stdout, "ERROR")
        survived += done.returncode == 0
        said = ["fails " + ", ".join(failed)] if failed else []
        said += [f"errors in {len(errors)} tests (e.g. {errors[0]})"] if errors else []
        said += [f"pytest exited {done.returncode}"] if done.returncode and not said else []
        line = f"{name}: {b.path}: {b.old!r} -> {b.new!r}\n    " + ("; ".join(said) or "SURVIVES")
        print(line, flush=True)
        lines.append(line)
    (work / "breaks.txt").write_text("\n".join(lines) + "\n")
    return survived


def copy_checkout(src: Path) -> None:
    """The checkout's tracked and untracked-not-ignored files into ``src`` (replaced)."""
    if src.exists():
        shutil.rmtree(src)
    files = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout.split(b"\0")
    for name in filter(None, files):
        path = ROOT / name.decode()
        if path.is_file():
            (src / name.decode()).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, src / name.decode())


def config_text(group: Group, work: Path, timeout: float) -> str:
    src = work / "src"
    tests = " ".join(f"tests/{t}" for t in group.tests if (src / "tests" / t).exists())
    select = f" -k {json.dumps(group.select)}" if group.select else ""
    command = (
        f"env PYTHONPATH={src} WARP_CACHE_PATH={work / 'warpcache'} {sys.executable} -m pytest -x -q "
        f"-p no:cacheprovider{select} {tests}"
    )
    return (
        "[cosmic-ray]\n"
        f'module-path = "{group.module}"\n'
        f"timeout = {timeout}\n"
        "excluded-modules = []\n"
        f"test-command = {json.dumps(command)}\n"
        "[cosmic-ray.distributor]\n"
        'name = "local"\n'
    )


def mutation_key(mutation) -> tuple[str, str, int]:
    return (str(mutation.module_path), mutation.operator_name, int(mutation.occurrence))


def survivors_of(db_path: Path) -> set[tuple[str, str, int]]:
    """The (module, operator, occurrence) of every mutant that survived in session ``db_path``,
    or that it had not run yet (a session stopped part way)."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome

    with use_db(str(db_path), WorkDB.Mode.open) as db:
        alive = {
            mutation_key(m)
            for item, result in db.completed_work_items
            if result.test_outcome == TestOutcome.SURVIVED
            for m in item.mutations
        }
        return alive | {mutation_key(m) for item in db.pending_work_items for m in item.mutations}


def keep_only(db_path: Path, keep, reason: str) -> None:
    """Mark every pending mutant of ``db_path`` for which ``keep(mutation)`` is false as skipped."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    with use_db(str(db_path), WorkDB.Mode.open) as db:
        for item in db.pending_work_items:
            if not all(keep(m) for m in item.mutations):
                db.set_result(item.job_id, WorkResult(output=reason, worker_outcome=WorkerOutcome.SKIPPED))


def run_group(name: str, group: Group, work: Path, timeout: float, earlier: Path | None) -> None:
    config = work / f"{name}.toml"
    config.write_text(config_text(group, work, timeout))
    db = work / f"{name}.sqlite"
    db.unlink(missing_ok=True)
    subprocess.run(["cosmic-ray", "init", str(config), str(db)], cwd=work / "src", check=True)
    keep_op, skip_op = re.compile(OPERATORS), re.compile(group.skip) if group.skip else None
    keep_only(
        db,
        lambda m: keep_op.match(m.operator_name) and not (skip_op and skip_op.match(m.operator_name)),
        "operator not in the run",
    )
    if earlier is not None and (earlier / f"{name}.sqlite").exists():  # a group not run there: all of it
        alive = survivors_of(earlier / f"{name}.sqlite")
        keep_only(db, lambda m: mutation_key(m) in alive, f"killed in {earlier}")
    subprocess.run(["cosmic-ray", "exec", str(config), str(db)], cwd=work / "src", check=True)


NOT_COMPILED = re.compile(r"WarpCodegen|Error while parsing function|Couldn't find function overload|TypeError")


def report(names: list[str], work: Path) -> int:
    """Print each group's counts and survivors; returns the number of survivors."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    total = 0
    print(f"{'group':>11} {'module':>26} {'run':>5} {'killed':>7} {'compile':>8} {'timeout':>8} {'survived':>9}")
    for name in names:
        db_path = work / f"{name}.sqlite"
        if not db_path.exists():
            continue
        with use_db(str(db_path), WorkDB.Mode.open) as db:
            done = [(i, r) for i, r in db.completed_work_items if r.worker_outcome != WorkerOutcome.SKIPPED]
            pending = len(db.pending_work_items)
        killed = [r for _, r in done if r.test_outcome == TestOutcome.KILLED]
        compile_ = sum(bool(NOT_COMPILED.search(r.output or "")) for r in killed)
        timeouts = sum((r.output or "") == "timeout" for r in killed)
        alive = [(i, r) for i, r in done if r.test_outcome == TestOutcome.SURVIVED]
        total += len(alive)
        more = f" ({pending} pending)" if pending else ""
        print(f"{name:>11} {GROUPS[name].module:>26} {len(done):>5} {len(killed):>7} {compile_:>8} {timeouts:>8} "
              f"{len(alive):>9}{more}")  # fmt: skip
        with open(work / f"{name}.survivors.txt", "w") as f:
            for item, result in sorted(alive, key=lambda ir: (ir[0].mutations[0].start_pos, ir[0].job_id)):
                m = item.mutations[0]
                f.write(f"## {m.module_path}:{m.start_pos[0]} {m.operator_name} #{m.occurrence}\n{result.diff}\n")
    return total


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("groups", nargs="*", help=f"groups to run (default: all): {', '.join(GROUPS)}")
    p.add_argument("--work", type=Path, default=Path("/tmp/warpfish-mutation"), help="scratch folder")
    p.add_argument("--timeout", type=float, default=600.0, help="seconds a mutant's tests may take (then: killed)")
    p.add_argument(
        "--survivors-of",
        type=Path,
        default=None,
        help="a --work folder: run only the mutants that survived there, or that it had not run",
    )
    p.add_argument("--report", action="store_true", help="print the last run's results, run nothing")
    p.add_argument("--breaks", nargs="*", default=None, help="run the named breaks (default: all) instead")
    args = p.parse_args(argv)
    if args.breaks is not None:
        names = args.breaks or list(BREAKS)
        unknown = sorted(set(names) - set(BREAKS))
        if unknown:
            p.error(f"unknown break(s) {unknown} (known: {list(BREAKS)})")
        args.work.mkdir(parents=True, exist_ok=True)
        survived = run_breaks(names, args.work)
        print(f"{len(names) - survived} of {len(names)} breaks fail a test; {args.work}/breaks.txt")
        return 1 if survived else 0
    names = list(args.groups) or list(GROUPS)
    unknown = sorted(set(names) - set(GROUPS))
    if unknown:
        p.error(f"unknown group(s) {', '.join(unknown)} (known: {', '.join(GROUPS)})")
    args.work.mkdir(parents=True, exist_ok=True)
    if not args.report:
        if shutil.which("cosmic-ray") is None:
            print("mutation.py: cosmic-ray is not installed (pip install '.[bench]')", file=sys.stderr)
            return 2
        copy_checkout(args.work / "src")
        for name in names:
            run_group(name, GROUPS[name], args.work, args.timeout, args.survivors_of)
    survivors = report(names, args.work)
    print(f"survivors' diffs: {args.work}/GROUP.survivors.txt ({survivors} in all)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
