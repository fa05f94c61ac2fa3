"""Renders a point cloud written by `gastereo infer --points` (binary PLY: x y z float, red green
blue uchar) as seen from a camera turned about the cloud's centre: a picture for the README.

    pip install numpy pillow && python scripts/render_points.py cloud.ply out.jpg [--yaw 30 --pitch -15]
"""
import argparse
import numpy as np
from PIL import Image


def read_ply(path):
    with open(path, "rb") as f:
        header = []
        while True:
            line = f.readline().decode("ascii").strip()
            header.append(line)
            if line == "end_header":
                break
        count = int(next(l for l in header if l.startswith("element vertex")).split()[-1])
        kind = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
        v = np.frombuffer(f.read(count * kind.itemsize), dtype=kind, count=count)
    return np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64), np.stack([v["r"], v["g"], v["b"]], 1)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("ply")
    p.add_argument("out")
    p.add_argument("--yaw", type=float, default=35.0)
    p.add_argument("--pitch", type=float, default=-20.0)
    p.add_argument("--size", default="900x600")
    p.add_argument("--zoom", type=float, default=1.9, help="focal length of the view, in image widths")
    p.add_argument("--far", type=float, default=98.0, help="drop points beyond this depth percentile")
    a = p.parse_args()
    xyz, rgb = read_ply(a.ply)
    keep = xyz[:, 2] <= np.percentile(xyz[:, 2], a.far)
    xyz, rgb = xyz[keep], rgb[keep]
    centre = np.median(xyz, 0)
    yaw, pitch = np.radians(a.yaw), np.radians(a.pitch)
    ry = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    rx = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]])
    # The new camera looks at the centre from as far as the original one did.
    p_cam = (xyz - centre) @ (rx @ ry).T + np.array([0, 0, centre[2]])
    w, h = map(int, a.size.split("x"))
    front = p_cam[:, 2] > 1e-6
    p_cam, rgb = p_cam[front], rgb[front]
    f = a.zoom * w
    u = np.round(f * p_cam[:, 0] / p_cam[:, 2] + w / 2).astype(int)
    v = np.round(f * p_cam[:, 1] / p_cam[:, 2] + h / 2).astype(int)
    image = np.full((h, w, 3), 255, np.uint8)
    depth = np.full((h, w), np.inf)
    # Far points first, so that nearer ones paint over them; each a 2×2 splat.
    order = np.argsort(-p_cam[:, 2])
    for du in (0, 1):
        for dv in (0, 1):
            uu, vv = u[order] + du, v[order] + dv
            ok = (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
            image[vv[ok], uu[ok]] = rgb[order][ok]
    Image.fromarray(image).save(a.out, quality=85)
    print(f"{len(xyz)} points drawn to {a.out}")


if __name__ == "__main__":
    main()
