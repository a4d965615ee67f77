#!/usr/bin/python3
"""Cross-checks hislam_eval against the independent numpy reference (evo_reference.py) on generated cases.

  /usr/bin/python3 tests/eval/cross_check_eval.py BUILD/.../hislam_eval [--mesh]

Needs python3-numpy and python3-scipy (Debian). Not run by CI. Exits non-zero on any disagreement.
"""
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import evo_reference  # noqa: E402


def random_rotation(rng, scale):
    v = rng.normal(size=3) * scale
    angle = np.linalg.norm(v)
    axis = v / angle if angle > 0 else np.array([1.0, 0, 0])
    return np.concatenate([axis * np.sin(angle / 2), [np.cos(angle / 2)]])  # qx qy qz qw


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def write_tum(path, stamps_text, positions, quats):
    with open(path, 'w') as f:
        f.write('# timestamp tx ty tz qx qy qz qw\n')
        for t, p, q in zip(stamps_text, positions, quats):
            f.write('%s %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n' % (t, *p, *q))


def make_case(rng, name, gt_rate, est_rate, duration, jitter, drop, est_offset, t0, digits):
    n_gt = int(duration * gt_rate)
    gt_t = t0 + np.arange(n_gt) / gt_rate
    pos = np.cumsum(rng.normal(scale=0.05, size=(n_gt, 3)), axis=0)
    quats = [random_rotation(rng, 0.0)]
    for _ in range(n_gt - 1):
        q = quat_mul(quats[-1], random_rotation(rng, 0.05))
        quats.append(q / np.linalg.norm(q))
    quats = np.array(quats)
    n_est = int(duration * est_rate)
    est_t = t0 + np.arange(n_est) / est_rate + est_offset + rng.uniform(-jitter, jitter, size=n_est)
    keep = rng.random(n_est) >= drop
    est_t = est_t[keep]
    # The estimate: nearest GT pose, transformed by a random Sim(3), plus noise.
    idx = np.clip(np.searchsorted(gt_t, est_t), 0, n_gt - 1)
    s = rng.uniform(0.2, 5.0)
    r = evo_reference.quat_to_matrix(*random_rotation(rng, 2.0))
    t = rng.normal(size=3) * 3
    est_pos = s * (pos[idx] + rng.normal(scale=0.02, size=(len(idx), 3))) @ r.T + t
    rq = random_rotation(rng, 0.0)
    est_q = np.array([quat_mul(rq, q) for q in quats[idx]])
    fmt = '%.' + str(digits) + 'f'
    return (name, [fmt % x for x in gt_t], pos, quats, [fmt % x for x in est_t], est_pos, est_q)


def run_json(command):
    out = subprocess.run(command, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError('%s failed: %s' % (' '.join(command), out.stderr))
    return out


def close(a, b, rel=1e-9, abs_=1e-12):
    return abs(a - b) <= max(abs_, rel * max(abs(a), abs(b)))


def check_ate(exe, tmp, rng):
    cases = [
        make_case(rng, 'gt100_est30_jitter', 100, 30, 30, 0.004, 0.1, 0.0, 1341847980.0, 4),
        make_case(rng, 'est_longer', 10, 60, 20, 0.002, 0.0, 0.003, 1305031102.0, 6),
        make_case(rng, 'equal_rates_offset', 30, 30, 20, 0.0, 0.0, 0.0099, 1000.0, 6),
        # |diff| = 0.01 s in decimal: kept or not depending on the doubles, as in evo.
        make_case(rng, 'boundary_offsets', 10, 10, 60, 0.0, 0.0, 0.01, 1341847980.0, 2),
        make_case(rng, 'boundary_small_t', 10, 10, 60, 0.0, 0.0, 0.01, 0.0, 2),
        make_case(rng, 'ties_midpoints', 100, 50, 10, 0.0, 0.0, 0.005, 1341847980.0, 3),
        make_case(rng, 'sparse_with_drops', 30, 25, 40, 0.03, 0.3, 0.0, 1341847980.1234, 9),
    ]
    failures = 0
    for name, gt_t, gt_p, gt_q, est_t, est_p, est_q in cases:
        gt_path, est_path = os.path.join(tmp, name + '_gt.txt'), os.path.join(tmp, name + '_est.txt')
        write_tum(gt_path, gt_t, gt_p, gt_q)
        write_tum(est_path, est_t, est_p, est_q)
        for align in ['sim3', 'se3', 'none']:
            json_path = os.path.join(tmp, 'out.json')
            run_json([exe, 'ate', '--gt', gt_path, '--est', est_path, '--align', align, '--json', json_path])
            ours = json.load(open(json_path))
            try:
                ref = evo_reference.evaluate_ate(gt_path, est_path, align, 0.01, 0.0)
            except ValueError as e:
                print('reference failed', name, e)
                failures += 1
                continue
            ok = ours['matched'] == ref['matched'] and close(ours['scale'], ref['scale'], 1e-9)
            for key in ['rmse', 'mean', 'median', 'std', 'min', 'max', 'sse']:
                ok = ok and close(ours['ate_m'][key], ref['ate_m'][key], 1e-7, 1e-10)
                ok = ok and close(ours['rpe_translation_m'][key], ref['rpe_translation_m'][key], 1e-7, 1e-10)
            print('%-22s %-5s matched %5d/%5d rmse %.12f vs %.12f  rpe %.12f vs %.12f  %s' %
                  (name, align, ours['matched'], ref['matched'], ours['ate_m']['rmse'], ref['ate_m']['rmse'],
                   ours['rpe_translation_m']['rmse'], ref['rpe_translation_m']['rmse'],
                   'OK' if ok else 'MISMATCH'))
            failures += 0 if ok else 1
    return failures


def write_ply_ascii(path, verts, tris):
    with open(path, 'w') as f:
        f.write('ply\nformat ascii 1.0\nelement vertex %d\n' % len(verts))
        f.write('property float x\nproperty float y\nproperty float z\n')
        f.write('element face %d\nproperty list uchar int vertex_indices\nend_header\n' % len(tris))
        for v in verts:
            f.write('%.7f %.7f %.7f\n' % tuple(v))
        for t in tris:
            f.write('3 %d %d %d\n' % tuple(t))


def sphere(radius_fn, stacks, slices):
    verts = [[0, 0, radius_fn(0.0, 0.0)]]
    for i in range(1, stacks):
        th = np.pi * i / stacks
        for j in range(slices):
            ph = 2 * np.pi * j / slices
            r = radius_fn(th, ph)
            verts.append([r * np.sin(th) * np.cos(ph), r * np.sin(th) * np.sin(ph), r * np.cos(th)])
    verts.append([0, 0, -radius_fn(np.pi, 0.0)])
    ring = lambda i, j: 1 + (i - 1) * slices + (j % slices)
    tris = [[0, ring(1, j), ring(1, j + 1)] for j in range(slices)]
    for i in range(1, stacks - 1):
        for j in range(slices):
            tris.append([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)])
            tris.append([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)])
    south = len(verts) - 1
    tris += [[south, ring(stacks - 1, j + 1), ring(stacks - 1, j)] for j in range(slices)]
    return np.array(verts), np.array(tris)


def check_mesh(exe, tmp):
    gt_v, gt_f = sphere(lambda th, ph: 1.0, 224, 224)
    est_v, est_f = sphere(lambda th, ph: 1.0 + 0.1 * np.sin(3 * th) * np.cos(5 * ph), 200, 250)
    gt_path, est_path = os.path.join(tmp, 'gt.ply'), os.path.join(tmp, 'est.ply')
    write_ply_ascii(gt_path, gt_v, gt_f)
    write_ply_ascii(est_path, est_v, est_f)
    json_path = os.path.join(tmp, 'mesh.json')
    run_json([exe, 'mesh', '--est', est_path, '--gt', gt_path, '--json', json_path])
    ours = json.load(open(json_path))
    ref = evo_reference.evaluate_mesh(est_path, gt_path, 200000, 0.05, 0)
    failures = 0
    for key in ['accuracy_cm', 'completion_cm']:
        ok = close(ours[key], ref[key], 0.02)
        print('mesh %-22s %.4f vs %.4f %s' % (key, ours[key], ref[key], 'OK' if ok else 'MISMATCH'))
        failures += 0 if ok else 1
    for key in ['completion_ratio_pct', 'precision_pct', 'recall_pct', 'fscore_pct']:
        ok = abs(ours[key] - ref[key]) < 0.6  # binomial noise on 200k samples: ~0.1 percentage points
        print('mesh %-22s %.4f vs %.4f %s' % (key, ours[key], ref[key], 'OK' if ok else 'MISMATCH'))
        failures += 0 if ok else 1
    return failures


def main():
    exe = sys.argv[1]
    rng = np.random.default_rng(2024)
    with tempfile.TemporaryDirectory() as tmp:
        failures = check_ate(exe, tmp, rng)
        if '--mesh' in sys.argv:
            failures += check_mesh(exe, tmp)
    print('%d mismatches' % failures)
    sys.exit(1 if failures else 0)


if __name__ == '__main__':
    main()
