"""Mutation spot-check: does each test module catch a deliberate bug in its subject?

For every entry of :data:`MUTATIONS` (one or more per test module) the script copies the
repository's tracked files to a scratch directory, applies one edit to the code under
test (a sign, a constant, a dropped term), runs the named test(s) of that module there and
reports whether they failed (the mutation is *killed*) or passed (it *survived*: the
module cannot tell the bug from the code). The working tree is never touched.

    PYTHONPATH=. python scripts/mutation_check.py                 # every mutation, its tests
    PYTHONPATH=. python scripts/mutation_check.py --module test_envs --full
    PYTHONPATH=. python scripts/mutation_check.py --json out.json

``--full`` runs the whole module instead of the named tests (slower; finds every test the
mutation breaks). Opt-in, not part of CI: a run takes minutes. Exit status 1 when a
mutation survives or no longer applies (the code moved: update its entry).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    module: str  # tests/<module>.py
    path: str  # file under test, relative to the repository
    old: str  # exact text, found exactly once
    new: str
    what: str  # the bug, in words
    tests: tuple[str, ...]  # the test(s) expected to catch it (-k expressions)
    profile: str = "dev"  # the hypothesis profile (tests/conftest.py) of the run


MUTATIONS: tuple[Mutation, ...] = (
    Mutation("test_agents", "agents/classical.py",
             'e = (slip - target) if self.task == "abs" else (target - slip)',
             'e = (target - slip) if self.task == "abs" else (target - slip)',
             "slip loop error sign flipped for braking",
             ("test_oracle_beats_everyone_and_full_brake_is_worst",)),
    Mutation("test_calibration", "estimators/load_net.py",
             "y = _sigmoid(z) @ self.w2 + self.b2",
             "y = _sigmoid(z) @ self.w2 + 1.02 * self.b2",
             "load network output bias off by 2 %",
             ("test_shipped",)),
    Mutation("test_contact_patch", "estimators/tracker_kernel.py",
             "and abs(dmax * fs - 1.0) <= 0.02):",
             "and abs(dmax * fs - 1.0) <= 0.2):",
             "the streaming rate check lets the largest spacing be 20 % off, not 2 %",
             ("time_checks",)),
    Mutation("test_contact_patch", "estimators/patch_kernel.py",
             "return i + min(max(0.5 * (y0 - y2) / d, -0.5), 0.5)",
             "return float(i)",
             "peak location without the parabolic sub-sample refinement",
             ("each_refinement",)),
    Mutation("test_contact_patch", "estimators/patch_kernel.py",
             "    return i + c, math.sqrt(max(var, 0.0))\n",
             "    return i + 0.0 * c, math.sqrt(max(var, 0.0))\n",
             "peak location without the (default) centroid sub-sample refinement",
             ("",)),
    Mutation("test_envs", "tire_env/envs/base.py",
             "            self.level = 0.5 * (x + 1.0)\n",
             "            self.level = 0.5 * (x + 0.98)\n",
             "continuous action mapped to 99 % of the command",
             ("test_full_brake_matches_the_locked_wheel_of_the_physics",)),
    Mutation("test_intelligent_tire", "tire_env/core/liner.py",
             "    circ = (om2 * ds + al * s) + (fz * sb - fx * cb)",
             "    circ = (om2 * ds + al * s) + (fz * sb + fx * cb)",
             "sign of the along-road specific force's circumferential share in the patch",
             ("",)),
    Mutation("test_kalman", "estimators/kf_kernel.py",
             "                FP[i, j] = acc + krk\n",
             "                FP[i, j] = acc\n",
             "Joseph-form covariance update without the K R K' term",
             ("",)),
    Mutation("test_load_net", "estimators/load_net.py",
             "return 1.0 / (1.0 + np.exp(-z))",
             "return 1.0 / (1.0 + np.exp(-1.01 * z))",
             "hidden-layer sigmoid 1 % steeper",
             ("",)),
    Mutation("test_multibody", "tire_env/physics/multibody.py",
             "return (torque + loaded * fx - r_e * fx, fx, mu, a, r_e, sigma, theta,",
             "return (torque - r_e * fx, fx, mu, a, r_e, sigma, theta,",
             "road-level moment of the longitudinal force dropped from the chassis",
             ("",)),
    Mutation("test_multibody_estimates", "tire_env/sensors/vehicle.py",
             "return (np.asarray(specific_force, dtype=float) - gravity * np.sin(th)) / np.cos(th)",
             "return (np.asarray(specific_force, dtype=float) + gravity * np.sin(th)) / np.cos(th)",
             "pitch correction of the chassis accelerometer with the wrong sign",
             ("",)),
    Mutation("test_params", "tire_env/params.py",
             'stiffness: float = bounded(30e3, 0.0, low_open=True, doc="spring rate [N/m]")',
             'stiffness: float = bounded(30e3, -10.0, low_open=True, doc="spring rate [N/m]")',
             "suspension stiffness bound lets a negative spring through",
             ("",)),
    Mutation("test_physics", "tire_env/core/tire.py",
             "    return a, c[RADIUS] - d / 3.0\n",
             "    return a, c[RADIUS] - d / 2.0\n",
             "effective rolling radius R − δ/2 instead of R − δ/3",
             ("",)),
    Mutation("test_pipeline", "estimators/pipeline.py",
             '"normal_load": load, "mu": fx / max(load, 1e-9), "slip": slip,',
             '"normal_load": load, "mu": fx / max(1.05 * load, 1e-9), "slip": slip,',
             "μ̂ divided by a load 5 % high",
             ("",)),
    Mutation("test_envs", "estimators/pipeline.py",
             '"normal_load": load, "mu": fx / max(load, 1e-9), "slip": slip,',
             '"normal_load": load, "mu": fx / max(1.05 * load, 1e-9), "slip": slip,',
             "μ̂ divided by a load 5 % high",
             ("test_the_friction_estimate_follows_the_true_mu_through_a_stop",)),
    Mutation("test_core", "tire_env/core/wheel.py",
             "    v_new = v_raw if v_raw > 0.0 else 0.0\n",
             "    v_new = v_raw\n",
             "the fused quasi-static step lets the body speed go negative",
             ("reverse_the_body",)),
    Mutation("test_reliability", "tire_env/envs/faults.py",
             "a[on] = np.clip(a[on] + f.bias, -self.accel_range, self.accel_range)",
             "a[on] = np.clip(a[on], -self.accel_range, self.accel_range)",
             "bias-step fault injects nothing",
             ("",)),
    Mutation("test_rl", "tire_env/envs/options.py",
             "level = [floor ** (0.5 * (1.0 - v)) for v in x.tolist()]",
             "level = [floor ** (0.5 * (1.0 - v)) ** 1.01 for v in x.tolist()]",
             "log action mapping slightly off",
             ("test_log_action",)),
    Mutation("test_references", "tire_env/core/tasks.py",
             "- lock_penalty * (1.0 if locked else 0.0) * dt / ideal_time",
             "- lock_penalty * (1.0 if locked else 0.0) * dt / ideal_time * 0.9",
             "lock penalty of the reward 10 % low",
             ("test_the_return_is_one_minus_d_over_d_star",)),
    Mutation("test_traction", "tire_env/core/tasks.py",
             "        acc[BEYOND_RUN] = 0.0\n",
             "        pass\n",
             "the beyond-peak run never ends: its longest run is the total time",
             ("tcs_holds_the_peak",)),
    Mutation("test_references", "tire_env/physics/multibody.py",
             "rest, su.stiffness, su.damping)",
             "rest, su.stiffness, 0.7 * su.damping)",
             "multibody suspension damper 30 % weak",
             ("rough_road", "cosine_bump")),
    Mutation("test_surfaces", "tire_env/surfaces.py",
             '"wet_asphalt": Burckhardt(0.857, 33.822, 0.347),',
             '"wet_asphalt": Burckhardt(0.857, 33.822, 0.247),',
             "a Burckhardt coefficient of wet asphalt",
             ("",)),
    Mutation("test_vector", "tire_env/envs/vector_tasks.py",
             "a_max = mu_prev * fz / self.model.mass",
             "a_max = mu_prev * fz / self.vehicle.mass",
             "vector ABS reward's a_max on the vehicle's mass, not the payload's",
             ("",)),
    Mutation("test_pipeline", "estimators/update_kernel.py",
             "    last_torque[i] = tq[r, k - 1]",
             "    last_torque[i] = tq[r, 0]",
             "the steady-state window holds its first torque instead of its last",
             ("steady_window", "reference_state")),
    Mutation("test_pipeline", "estimators/update_kernel.py",
             "    y += consts[N_B2]",
             "    y += 0.98 * consts[N_B2]",
             "the kernel's load network output bias off by 2 %",
             ("load_network_equals",)),
    Mutation("test_pipeline", "estimators/update_kernel.py",
             "                a_hist[i, slot, 1] = a_step[i]",
             "                a_hist[i, slot, 1] = 0.0",
             "the load transfer's history of step a_x is never filled",
             ("multibody_pipeline_with_load_transfer",)),
    Mutation("test_intelligent_tire", "tire_env/core/encoder.py",
             "            a = a + eccentricity * math.sin(a + phase)",
             "            a = a + eccentricity * math.sin(a)",
             "the one-wheel encoder read ignores the code wheel's eccentricity phase",
             ("one_wheel_encoder_reads",)),
    Mutation("test_sensor_rows", "tire_env/core/sensing.py",
             "        pb = (pc if om0 >= 0.0 else pc + 1.0) * res",
             "        pb = pc * res",
             "the encoder's back-filled edges ignore the direction of turning",
             ("back_fill",)),
    Mutation("test_sensor_rows", "tire_env/core/sensing.py",
             "                v = v + (0.0 + accel_std * an[i, pa + j])",
             "                v = v + (0.0 + accel_std * an[i, j])",
             "the chassis accelerometer reads the same normals every step",
             ("single_wheel_rows",)),
    Mutation("test_sensor_rows", "tire_env/core/sensing.py",
             "            v = rec[4, i, zoh[j]] * gain",
             "            v = rec[4, i, zoh[j] - 1] * gain",
             "the torque sensor holds the physics state before the sample's",
             ("single_wheel_rows",)),
    Mutation("test_vehicle_sensors", "tire_env/sensors/vehicle.py",
             "biases[0, 0], biases[1, 0] = self.bias, self.extra_bias",
             "biases[0, 0], biases[1, 0] = 0.0, self.extra_bias",
             "the chassis accelerometer's drawn bias is never added",
             ("",)),
)


def _copy_tree(dst: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for rel in filter(None, files):
        src = ROOT / rel
        if src.is_file():
            out = dst / rel
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, out)


def run_one(m: Mutation, *, full: bool, timeout: float) -> dict[str, object]:
    row: dict[str, object] = {"module": m.module, "file": m.path, "mutation": m.what}
    text = (ROOT / m.path).read_text()
    if not m.old or text.count(m.old) != 1:
        row.update(status="not applied", detail=f"text found {text.count(m.old) if m.old else 0}"
                                                 " times (the code moved: update the entry)")
        return row
    with tempfile.TemporaryDirectory(prefix="mutant-") as tmp:
        work = Path(tmp)
        _copy_tree(work)
        (work / m.path).write_text(text.replace(m.old, m.new))
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
               "-m", "not slow or slow", f"tests/{m.module}.py"]
        ks = [k for k in m.tests if k]
        if ks and not full:
            cmd += ["-k", " or ".join(ks)]
        env = dict(os.environ, PYTHONPATH=str(work), HYPOTHESIS_PROFILE=m.profile)
        t0 = time.monotonic()
        try:
            res = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True,
                                 timeout=timeout)
        except subprocess.TimeoutExpired:
            row.update(status="timeout", seconds=round(time.monotonic() - t0))
            return row
        out = res.stdout + res.stderr
        failed = [ln.split(" ", 2)[1] for ln in out.splitlines() if ln.startswith(("FAILED ", "ERROR "))]
        if res.returncode == 0:
            row.update(status="SURVIVED", detail=out.strip().splitlines()[-1])
        elif failed:
            row.update(status="killed", failing=failed[0].split("::", 1)[-1])
        else:
            row.update(status="error", detail="\n".join(out.strip().splitlines()[-5:]))
        row["seconds"] = round(time.monotonic() - t0)
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--module", action="append", help="only this test module (repeatable)")
    parser.add_argument("--full", action="store_true", help="run the whole module per mutation")
    parser.add_argument("--timeout", type=float, default=900.0, help="per mutation [s]")
    parser.add_argument("--json", help="also write the rows to this JSON file")
    args = parser.parse_args(argv)
    rows = []
    for m in MUTATIONS:
        if args.module and m.module not in args.module:
            continue
        row = run_one(m, full=args.full, timeout=args.timeout)
        rows.append(row)
        print(f"| {row['module']} | {row['file']}: {row['mutation']} | {row['status']} | "
              f"{row.get('failing', row.get('detail', ''))} |", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0 if all(r["status"] == "killed" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
