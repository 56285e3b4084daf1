#!/usr/bin/env python3
"""Writes a realistic Objectron `geometry.pbdata` from a real ARKit pose log.

Poses come from a trajectory file (`timestamp_ns r11 r12 r13 tx r21 ... tz`, the sensor's
landscape camera, e.g. ../shared/assets/trajectories/arkit-pyojinkim/ARKit_camera_pose.txt).
Each record is an ARFrame as an iPhone writes it for 1920x1440 sensor images: ARKit-like
intrinsics, `transform` (world_from_camera, row-major), view and projection matrices, a
light estimate with 27 spherical-harmonics coefficients (ARKit's channel-major order) and a
primary light, and plane anchors: a horizontal floor that grows as the session goes on and
a vertical wall. Messages are built with the Python protobuf runtime from Objectron's own
.proto files, independently of arsynth's Rust definitions.

The default intrinsics are the bundled trajectory scene's (`arsynth make-assets
--trajectory`, 480x640 portrait) scaled 3x and turned to the sensor's landscape, so frames
rendered by make-assets along the same poses match this session.

Usage: make_session.py --trajectory T --start 300 --step 2 --frames 24 --out geometry.pbdata
"""
import argparse
import math
import os
import struct
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import objectron_pb  # noqa: E402

FLOOR_Y = -1.3  # the bundled scenes' floor height (src/commands/make_assets.rs)


def read_trajectory(path, start, step, frames):
    poses = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            v = [float(x) for x in line.split()]
            if len(v) != 13:
                raise ValueError(f"{path}: expected 13 numbers per line, got {len(v)}")
            rows = [v[1:5], v[5:9], v[9:13], [0.0, 0.0, 0.0, 1.0]]
            poses.append((v[0] * 1e-9, rows))
    picked = poses[start::step][:frames]
    if len(picked) < 2:
        raise ValueError(f"{path}: too few poses after {start}")
    return picked


def invert_rigid(m):
    r = [[m[i][j] for j in range(3)] for i in range(3)]
    t = [m[i][3] for i in range(3)]
    rt = [[r[j][i] for j in range(3)] for i in range(3)]
    ti = [-sum(rt[i][k] * t[k] for k in range(3)) for i in range(3)]
    return [rt[0] + [ti[0]], rt[1] + [ti[1]], rt[2] + [ti[2]], [0.0, 0.0, 0.0, 1.0]]


def gl_projection(fx, fy, cx, cy, w, h, near=0.001, far=1000.0):
    return [
        [2 * fx / w, 0.0, -(2 * cx / w - 1), 0.0],
        [0.0, 2 * fy / h, -(1 - 2 * cy / h), 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ]


def sh_basis(x, y, z):
    """Real spherical harmonics up to l = 2, in the order (0,0) (1,-1) (1,0) (1,1) (2,-2) (2,-1) (2,0) (2,1) (2,2)."""
    c0, c1, c2, c3, c4 = 0.28209479177387814, 0.4886025119029199, 1.0925484305920792, 0.31539156525252005, 0.5462742152960396
    return [c0, c1 * y, c1 * z, c1 * x, c2 * x * y, c2 * y * z, c3 * (3 * z * z - 1), c2 * x * z, c4 * (x * x - y * y)]


def flat(rows):
    return [float(v) for row in rows for v in row]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trajectory", required=True)
    ap.add_argument("--start", type=int, default=300)
    ap.add_argument("--step", type=int, default=2)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--out", required=True)
    ap.add_argument("--proto-dir", default=os.path.join(os.path.dirname(__file__), "../../../shared/formats/objectron"))
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1440)
    ap.add_argument("--focal", type=float, default=3 * 0.81 * 640)
    ap.add_argument("--cx", type=float, default=3 * (320 - 1.3))
    ap.add_argument("--cy", type=float, default=1440 - 3 * (240 + 1.7))
    args = ap.parse_args()

    pb = objectron_pb.load(args.proto_dir)["a_r_capture_metadata_pb2"]
    poses = read_trajectory(args.trajectory, args.start, args.step, args.frames)
    w, h, f, cx, cy = args.width, args.height, args.focal, args.cx, args.cy
    mean_eye = [sum(p[1][i][3] for p in poses) / len(poses) for i in range(3)]
    yaw = 0.4  # ARKit aligns a plane's extent with what it saw, not with the world axes
    floor = [
        [math.cos(yaw), 0.0, math.sin(yaw), mean_eye[0]],
        [0.0, 1.0, 0.0, FLOOR_Y],
        [-math.sin(yaw), 0.0, math.cos(yaw), mean_eye[2]],
        [0.0, 0.0, 0.0, 1.0],
    ]
    # A wall 3 m ahead of the first camera, facing it (local +y is the normal, toward -z world).
    wall = [
        [1.0, 0.0, 0.0, mean_eye[0]],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0, mean_eye[2] - 3.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
    light_travel = [0.3, -1.0, 0.2]
    n = math.sqrt(sum(v * v for v in light_travel))
    light_travel = [v / n for v in light_travel]
    out = bytearray()
    t0 = poses[0][0]
    for i, (t, pose) in enumerate(poses):
        s = t - t0
        frame = pb.ARFrame()
        frame.timestamp = t
        cam = frame.camera
        cam.tracking_state = pb.ARCamera.NORMAL
        cam.tracking_state_reason = pb.ARCamera.NONE
        cam.transform.extend(flat(pose))
        cam.image_resolution_width = w
        cam.image_resolution_height = h
        cam.intrinsics.extend([f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0])
        cam.projection_matrix.extend(flat(gl_projection(f, f, cx, cy, w, h)))
        cam.view_matrix.extend(flat(invert_rigid(pose)))

        light = frame.light_estimate
        light.ambient_intensity = 950.0 + 120.0 * math.sin(0.8 * s)
        light.ambient_color_temperature = 5200.0 + 300.0 * math.cos(0.5 * s)
        # Radiance: a warm directional source (toward the light = -travel) over a dimmer
        # bluish ambient, projected on the SH basis; ARKit's order is 9 red, 9 green, 9 blue.
        toward = [-v for v in light_travel]
        y_dir = sh_basis(*toward)
        sun, amb = [1.0, 0.92, 0.8], [0.35, 0.4, 0.5]
        for c in range(3):
            coeffs = [sun[c] * y for y in y_dir]
            coeffs[0] += amb[c] * math.sqrt(4 * math.pi)
            light.spherical_harmonics_coefficients.extend(coeffs)
        light.primary_light_direction.x, light.primary_light_direction.y, light.primary_light_direction.z = light_travel
        light.primary_light_intensity = 900.0

        # The floor grows as more of it is seen; its boundary is an irregular 10-gon.
        grow = 0.6 + 0.4 * (i + 1) / len(poses)
        anchor = frame.plane_anchor.add()
        anchor.identifier = "A1B2C3D4-FLOOR"
        anchor.transform.extend(flat(floor))
        anchor.alignment = pb.ARPlaneAnchor.HORIZONTAL
        anchor.classification_supported = True
        anchor.classification = pb.ARPlaneAnchor.FLOOR
        anchor.center.x, anchor.center.y, anchor.center.z = 0.05, 0.0, -0.03
        anchor.extent.x, anchor.extent.y, anchor.extent.z = 3.6 * grow, 0.0, 3.2 * grow
        for j in range(10):
            a = j / 10 * 2 * math.pi
            r = grow * (1.5 + 0.15 * math.sin(3 * a))
            v = anchor.geometry.boundary_vertices.add()
            v.x, v.y, v.z = r * math.cos(a), 0.0, r * math.sin(a)
        anchor.geometry.boundary_vertex_count = 10
        if i >= len(poses) // 2:
            anchor = frame.plane_anchor.add()
            anchor.identifier = "E5F6A7B8-WALL"
            anchor.transform.extend(flat(wall))
            anchor.alignment = pb.ARPlaneAnchor.VERTICAL
            anchor.center.x, anchor.center.y, anchor.center.z = 0.0, 0.0, 0.0
            anchor.extent.x, anchor.extent.y, anchor.extent.z = 2.0, 0.0, 1.5

        body = frame.SerializeToString()
        out += struct.pack("<I", len(body)) + body
    with open(args.out, "wb") as fh:
        fh.write(out)
    print(f"wrote {len(poses)} ARFrame records ({len(out)} bytes) to {args.out}")


if __name__ == "__main__":
    main()
