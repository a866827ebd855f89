"""An analytic scene written as a COLMAP model (TEXT or BINARY, pinhole or distorted) and as an eval scan.

The writers here are independent of the library's: COLMAP's documented text and binary layouts, and
the reconstruction's documented rules (depth percentiles 1/99 widened by 10 % of their spread for a view
whose points cover the image, MVSNet's view score).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from kornia.geometry.calibration import undistort_points

from mvsblocks.io import view_selection_scores, write_eval_layout, write_image
from mvsblocks.synthetic import make_sample, render_depth

H, W, NUM_VIEWS, NUM_DEPTH = 64, 96, 4, 192
MODEL_IDS = {"SIMPLE_PINHOLE": 0, "PINHOLE": 1, "SIMPLE_RADIAL": 2, "RADIAL": 3, "OPENCV": 4}


class Scene(NamedTuple):
    images: np.ndarray  # (V, H, W, 3) float in [0, 1]
    K: np.ndarray  # (V, 3, 3) library convention
    E: np.ndarray  # (V, 4, 4)
    depth: np.ndarray  # (V, H, W) exact
    xyz: np.ndarray  # (P, 3) sparse points
    visibility: np.ndarray  # (V, P)


def make_scene(seed: int = 0) -> Scene:
    sample = make_sample(seed, num_views=NUM_VIEWS, height=H, width=W, num_depth=32, with_points=False)
    depth, _ = render_depth(sample.scene, sample.intrinsics, sample.extrinsics, H, W)
    K, E, depth = sample.intrinsics.double().numpy(), sample.extrinsics.double().numpy(), depth.double().numpy()
    points = []
    for v in range(NUM_VIEWS):  # back-project a coarse pixel grid of every view
        vs, us = np.mgrid[2:H:7, 3:W:7]
        z = depth[v, vs, us]
        keep = z > 0
        pix = np.stack([us[keep] * z[keep], vs[keep] * z[keep], z[keep]])
        cam = np.linalg.inv(K[v]) @ pix
        world = np.linalg.inv(E[v]) @ np.vstack([cam, np.ones(cam.shape[1])])
        points.append(world[:3].T)
    xyz = np.concatenate(points)
    visibility = np.zeros((NUM_VIEWS, len(xyz)), bool)
    for v in range(NUM_VIEWS):
        cam = E[v, :3, :3] @ xyz.T + E[v, :3, 3:]
        uv = (K[v] @ cam)[:2] / cam[2]
        u, w = np.round(uv).astype(int)
        inside = (cam[2] > 0) & (u >= 0) & (u < W) & (w >= 0) & (w < H)
        seen = np.zeros(len(xyz))
        seen[inside] = depth[v, w[inside], u[inside]]
        visibility[v] = inside & (np.abs(seen - cam[2]) < 0.01 * cam[2])
    images = sample.images.permute(0, 2, 3, 1).double().numpy()
    return Scene(images, K, E, depth, xyz, visibility)


def rotmat_to_qvec(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method, w >= 0)."""
    m = R
    if np.trace(m) > 0:
        s = 2 * np.sqrt(np.trace(m) + 1)
        q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2 * np.sqrt(1 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2 * np.sqrt(1 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2 * np.sqrt(1 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4]
    q = np.asarray(q, dtype=np.float64)
    return q if q[0] >= 0 else -q


def distort_images(images: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The images a camera with OpenCV distortion ``dist`` takes of the pinhole ``images``."""
    out = []
    for image, k in zip(images, K):
        vs, us = np.mgrid[0:H, 0:W].astype(np.float64)
        grid = torch.from_numpy(np.stack([us.ravel(), vs.ravel()], -1))
        source = undistort_points(grid, torch.from_numpy(k), torch.from_numpy(dist), num_iters=20).numpy()
        norm = np.stack([2 * source[:, 0] / (W - 1) - 1, 2 * source[:, 1] / (H - 1) - 1], -1).reshape(1, H, W, 2)
        tensor = torch.from_numpy(image).permute(2, 0, 1)[None]
        sampled = F.grid_sample(tensor, torch.from_numpy(norm), align_corners=True, padding_mode="border")
        out.append(sampled[0].permute(1, 2, 0).numpy())
    return np.stack(out)


def _camera_params(model: str, k: np.ndarray, dist: np.ndarray) -> list:
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2] + 0.5, k[1, 2] + 0.5
    return [fx, fy, cx, cy] if model == "PINHOLE" else [fx, fy, cx, cy, *dist]


def _tracks(scene: Scene):
    """Per view the 2D points (COLMAP pixels, point ids) and per point its (image id, index) track."""
    observations = [[] for _ in range(NUM_VIEWS)]
    tracks = [[] for _ in range(len(scene.xyz))]
    for v in range(NUM_VIEWS):
        cam = scene.E[v, :3, :3] @ scene.xyz.T + scene.E[v, :3, 3:]
        uv = ((scene.K[v] @ cam)[:2] / cam[2]).T + 0.5
        for p in np.flatnonzero(scene.visibility[v]):
            tracks[p].append((v + 1, len(observations[v])))
            observations[v].append((uv[p, 0], uv[p, 1], p + 1))
    return observations, tracks


def write_colmap(scene: Scene, root: Path, binary: bool, model: str = "PINHOLE", dist=np.zeros(4)) -> Path:
    """A COLMAP workspace ``root/{images, sparse}``; returns ``root``."""
    images = distort_images(scene.images, scene.K, dist) if model != "PINHOLE" else scene.images
    for v in range(NUM_VIEWS):
        write_image(root / "images" / f"view{v}.png", images[v])
    sparse = root / "sparse"
    sparse.mkdir(parents=True)
    observations, tracks = _tracks(scene)
    cams = [(v + 1, model, W, H, _camera_params(model, scene.K[v], dist)) for v in range(NUM_VIEWS)]
    poses = [(v + 1, rotmat_to_qvec(scene.E[v, :3, :3]), scene.E[v, :3, 3], v + 1, f"view{v}.png") for v in range(4)]
    (_write_binary if binary else _write_text)(sparse, cams, poses, observations, tracks, scene.xyz)
    return root


def _write_text(sparse, cams, poses, observations, tracks, xyz) -> None:
    lines = [f"{cid} {m} {w} {h} {' '.join(repr(float(p)) for p in ps)}\n" for cid, m, w, h, ps in cams]
    (sparse / "cameras.txt").write_text("# cameras\n" + "".join(lines))
    lines = []
    for (iid, q, t, cid, name), obs in zip(poses, observations):
        lines.append(f"{iid} {' '.join(map(repr, q.tolist()))} {' '.join(map(repr, t.tolist()))} {cid} {name}\n")
        lines.append(" ".join(f"{float(x)!r} {float(y)!r} {pid}" for x, y, pid in obs) + "\n")
    (sparse / "images.txt").write_text("".join(lines))
    lines = []
    for p, (point, track) in enumerate(zip(xyz, tracks)):
        entries = " ".join(f"{i} {j}" for i, j in track)
        lines.append(f"{p + 1} {' '.join(map(repr, point.tolist()))} 128 64 32 0.5 {entries}\n")
    (sparse / "points3D.txt").write_text("".join(lines))


def _write_binary(sparse, cams, poses, observations, tracks, xyz) -> None:
    data = struct.pack("<Q", len(cams))
    for cid, m, w, h, ps in cams:
        data += struct.pack("<iiQQ", cid, MODEL_IDS[m], w, h) + struct.pack(f"<{len(ps)}d", *ps)
    (sparse / "cameras.bin").write_bytes(data)
    data = struct.pack("<Q", len(poses))
    for (iid, q, t, cid, name), obs in zip(poses, observations):
        data += struct.pack("<i7di", iid, *q, *t, cid) + name.encode() + b"\x00" + struct.pack("<Q", len(obs))
        data += b"".join(struct.pack("<ddq", x, y, pid) for x, y, pid in obs)
    (sparse / "images.bin").write_bytes(data)
    data = struct.pack("<Q", len(xyz))
    for p, (point, track) in enumerate(zip(xyz, tracks)):
        data += struct.pack("<Q3d3BdQ", p + 1, *point, 128, 64, 32, 0.5, len(track))
        data += b"".join(struct.pack("<ii", i, j) for i, j in track)
    (sparse / "points3D.bin").write_bytes(data)


def write_eval_scan(scene: Scene, root: Path) -> Path:
    """The same scene in the evaluation layout, with the importer's documented ranges and pairs."""
    d_min, d_max = [], []
    for v in range(NUM_VIEWS):
        z = (scene.E[v, :3, :3] @ scene.xyz[scene.visibility[v]].T + scene.E[v, :3, 3:])[2]
        lo, hi = np.percentile(z, (1.0, 99.0))
        assert z.max() <= 1.5 * hi  # a closed view: no probe widens its range
        width = max(hi - lo, 1e-2 * hi)
        d_min.append(max(lo - 0.1 * width, 0.5 * lo))
        d_max.append(hi + 0.1 * width)
    d_min, d_max = np.array(d_min), np.array(d_max)
    centres = np.stack([-e[:3, :3].T @ e[:3, 3] for e in scene.E])
    scores = view_selection_scores(centres, scene.xyz, scene.visibility)
    pairs = []
    for v in range(NUM_VIEWS):
        order = [int(j) for j in np.argsort(-scores[v], kind="stable") if j != v and scores[v, j] > 0]
        pairs.append((v, [(j, float(scores[v, j])) for j in order]))
    interval = (d_max - d_min) / (NUM_DEPTH - 1)
    return write_eval_layout(
        root, "scan", scene.images, scene.K, scene.E, d_min, interval, NUM_DEPTH, pairs, depth_max=d_max
    )
