#!/usr/bin/python3
"""Independent numpy/scipy reference for the hislam_eval metrics, used to cross-check the C++ code.

Not part of CI (it needs python3-numpy and python3-scipy from Debian). Written from the published protocol
descriptions (evo's APE/RPE with timestamp association and Umeyama alignment; iMAP / NICE-SLAM mesh metrics),
without evo's or NICE-SLAM's code.

  evo_reference.py ate GT.txt EST.txt [--align sim3|se3|none] [--max-dt 0.01]       -> JSON on stdout
  evo_reference.py mesh EST.ply GT.ply [--samples 200000] [--threshold 0.05] [--seed 0] -> JSON on stdout

The mesh sampler here deliberately differs from the C++ one (parallelogram fold instead of the sqrt trick and
numpy's generator): both are uniform, so results agree up to sampling noise only.
"""
import argparse
import json
import re
import struct
import sys

import numpy as np
from scipy.spatial import cKDTree


# ----------------------------------------------------------------------------------------------- trajectories
def read_tum(path):
    stamps, poses = [], []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith('#'):
                continue
            fields = [x for x in re.split(r'[\s,]+', line) if x]
            if len(fields) != 8:
                raise ValueError('%s: bad line %r' % (path, line))
            values = [float(x) for x in fields]
            stamps.append(values[0])
            poses.append(values[1:])
    return np.array(stamps, dtype=np.float64), np.array(poses, dtype=np.float64)


def quat_to_matrix(qx, qy, qz, qw):
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def to_matrices(poses):
    mats = np.tile(np.eye(4), (len(poses), 1, 1))
    for k, p in enumerate(poses):
        mats[k, :3, :3] = quat_to_matrix(*p[3:7])
        mats[k, :3, 3] = p[:3]
    return mats


def associate(ref_stamps, est_stamps, max_diff, offset=0.0):
    """Shorter side iterated (the estimate on equal length); argmin |diff|, first on ties, <= max_diff."""
    est_longer = len(est_stamps) > len(ref_stamps)
    if est_longer:
        iterated, searched = ref_stamps, est_stamps + offset
    else:
        iterated, searched = est_stamps, ref_stamps + (-offset)
    pairs_iter, pairs_search = [], []
    for i, t in enumerate(iterated):
        diffs = np.abs(searched - t)
        j = int(np.argmin(diffs))
        if diffs[j] <= max_diff:
            pairs_iter.append(i)
            pairs_search.append(j)
    if est_longer:
        return np.array(pairs_iter, dtype=int), np.array(pairs_search, dtype=int)
    return np.array(pairs_search, dtype=int), np.array(pairs_iter, dtype=int)


def umeyama(source, target, with_scale):
    """target ~ s R source + t; inputs n x 3."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    xs, xt = source - mu_s, target - mu_t
    var_s = (xs ** 2).sum() / len(source)
    cov = xt.T @ xs / len(source)
    u, d, vt = np.linalg.svd(cov)
    fix = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        fix[2, 2] = -1
    r = u @ fix @ vt
    s = np.trace(np.diag(d) @ fix) / var_s if with_scale else 1.0
    t = mu_t - s * r @ mu_s
    return r, t, s


def stats(errors):
    e = np.asarray(errors, dtype=np.float64)
    if e.size == 0:
        return {'count': 0}
    return {'count': int(e.size), 'rmse': float(np.sqrt(np.mean(e ** 2))), 'mean': float(np.mean(e)),
            'median': float(np.median(e)), 'std': float(np.std(e)), 'min': float(np.min(e)),
            'max': float(np.max(e)), 'sse': float(np.sum(e ** 2))}


def evaluate_ate(gt_path, est_path, align, max_diff, offset):
    ref_stamps, ref_poses = read_tum(gt_path)
    est_stamps, est_poses = read_tum(est_path)
    ri, ei = associate(ref_stamps, est_stamps, max_diff, offset)
    if len(ri) == 0:
        raise ValueError('no matches')
    q = to_matrices(ref_poses[ri])
    p = to_matrices(est_poses[ei])
    r, t, s = np.eye(3), np.zeros(3), 1.0
    if align != 'none':
        r, t, s = umeyama(p[:, :3, 3], q[:, :3, 3], align == 'sim3')
    aligned = p.copy()
    aligned[:, :3, 3] *= s  # scale the positions, then apply the rigid transform on the left
    rigid = np.eye(4)
    rigid[:3, :3], rigid[:3, 3] = r, t
    aligned = np.einsum('ij,njk->nik', rigid, aligned)
    ape = np.linalg.norm(q[:, :3, 3] - aligned[:, :3, 3], axis=1)
    rpe = []
    for i in range(len(q) - 1):
        q_rel = np.linalg.inv(q[i]) @ q[i + 1]
        p_rel = np.linalg.inv(aligned[i]) @ aligned[i + 1]
        e = np.linalg.inv(q_rel) @ p_rel
        rpe.append(np.linalg.norm(e[:3, 3]))
    return {'matched': int(len(ri)), 'scale': float(s), 'ate_m': stats(ape), 'rpe_translation_m': stats(rpe),
            'reference_indices': ri.tolist(), 'estimate_indices': ei.tolist()}


# ------------------------------------------------------------------------------------------------ meshes
PLY_TYPES = {'char': 'b', 'int8': 'b', 'uchar': 'B', 'uint8': 'B', 'short': 'h', 'int16': 'h', 'ushort': 'H',
             'uint16': 'H', 'int': 'i', 'int32': 'i', 'uint': 'I', 'uint32': 'I', 'float': 'f',
             'float32': 'f', 'double': 'd', 'float64': 'd'}


def read_ply(path):
    """Vertices (x, y, z) and triangle faces of an ascii or binary PLY (no other elements needed here)."""
    with open(path, 'rb') as f:
        data = f.read()
    end = data.index(b'end_header') + len(b'end_header')
    end = data.index(b'\n', end) + 1
    header = data[:end].decode('ascii').splitlines()
    fmt = None
    elements = []
    for line in header:
        w = line.split()
        if not w:
            continue
        if w[0] == 'format':
            fmt = w[1]
        elif w[0] == 'element':
            elements.append([w[1], int(w[2]), []])
        elif w[0] == 'property':
            if w[1] == 'list':
                elements[-1][2].append((w[4], 'list', w[2], w[3]))
            else:
                elements[-1][2].append((w[2], w[1]))
    body = data[end:]
    verts, faces = None, []
    if fmt == 'ascii':
        tokens = body.split()
        pos = 0
        for name, count, props in elements:
            rows = []
            for _ in range(count):
                row = {}
                for prop in props:
                    if prop[1] == 'list':
                        n = int(tokens[pos]); pos += 1
                        row[prop[0]] = [int(x) for x in tokens[pos:pos + n]]; pos += n
                    else:
                        row[prop[0]] = float(tokens[pos]); pos += 1
                rows.append(row)
            if name == 'vertex':
                verts = np.array([[r['x'], r['y'], r['z']] for r in rows])
            elif name == 'face':
                key = 'vertex_indices' if 'vertex_indices' in rows[0] else 'vertex_index'
                faces = [r[key] for r in rows]
    else:
        endian = '<' if fmt == 'binary_little_endian' else '>'
        pos = 0
        for name, count, props in elements:
            if all(p[1] != 'list' for p in props):
                rec = endian + ''.join(PLY_TYPES[p[1]] for p in props)
                size = struct.calcsize(rec)
                arr = np.array(list(struct.iter_unpack(rec, body[pos:pos + size * count])), dtype=np.float64)
                pos += size * count
                if name == 'vertex':
                    names = [p[0] for p in props]
                    verts = arr[:, [names.index('x'), names.index('y'), names.index('z')]]
            else:
                for _ in range(count):
                    row = []
                    for prop in props:
                        if prop[1] == 'list':
                            c = struct.unpack_from(endian + PLY_TYPES[prop[2]], body, pos)[0]
                            pos += struct.calcsize(PLY_TYPES[prop[2]])
                            vals = struct.unpack_from(endian + PLY_TYPES[prop[3]] * c, body, pos)
                            pos += struct.calcsize(PLY_TYPES[prop[3]]) * c
                            row = list(vals)
                        else:
                            pos += struct.calcsize(PLY_TYPES[prop[1]])
                    if name == 'face':
                        faces.append(row)
    tris = []
    for poly in faces:
        for k in range(1, len(poly) - 1):
            tris.append([poly[0], poly[k], poly[k + 1]])
    return verts, np.array(tris, dtype=np.int64)


def sample_surface(verts, tris, n, rng):
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    cum = np.cumsum(area)
    face = np.searchsorted(cum, rng.random(n) * cum[-1], side='right')
    face = np.minimum(face, len(tris) - 1)
    uv = rng.random((n, 2))
    fold = uv.sum(axis=1) > 1.0  # fold the far half of the parallelogram back into the triangle
    uv[fold] = 1.0 - uv[fold]
    a, b, c = a[face], b[face], c[face]
    return a + uv[:, :1] * (b - a) + uv[:, 1:] * (c - a)


def evaluate_mesh(est_path, gt_path, samples, threshold, seed):
    rng = np.random.default_rng(seed)
    est = sample_surface(*read_ply(est_path), samples, rng)
    gt = sample_surface(*read_ply(gt_path), samples, rng)
    d_est = cKDTree(gt).query(est)[0]   # accuracy side
    d_gt = cKDTree(est).query(gt)[0]    # completion side
    precision, recall = np.mean(d_est < threshold), np.mean(d_gt < threshold)
    f = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return {'accuracy_cm': 100 * float(d_est.mean()), 'completion_cm': 100 * float(d_gt.mean()),
            'completion_ratio_pct': 100 * float(recall), 'precision_pct': 100 * float(precision),
            'recall_pct': 100 * float(recall), 'fscore_pct': 100 * float(f)}


def main():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest='command', required=True)
    ate = sub.add_parser('ate')
    ate.add_argument('gt')
    ate.add_argument('est')
    ate.add_argument('--align', default='sim3', choices=['sim3', 'se3', 'none'])
    ate.add_argument('--max-dt', type=float, default=0.01)
    ate.add_argument('--t-offset', type=float, default=0.0)
    mesh = sub.add_parser('mesh')
    mesh.add_argument('est')
    mesh.add_argument('gt')
    mesh.add_argument('--samples', type=int, default=200000)
    mesh.add_argument('--threshold', type=float, default=0.05)
    mesh.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    if args.command == 'ate':
        result = evaluate_ate(args.gt, args.est, args.align, args.max_dt, args.t_offset)
    else:
        result = evaluate_mesh(args.est, args.gt, args.samples, args.threshold, args.seed)
    json.dump(result, sys.stdout)
    print()


if __name__ == '__main__':
    main()
