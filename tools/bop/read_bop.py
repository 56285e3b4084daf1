#!/usr/bin/env python3
"""Reads arsynth's BOP export (DATASET/bop/) as a BOP user would, from the BOP toolkit's
docs/bop_datasets_format.md, and checks it against the arsynth dataset it came from.

Written from the format document, not from arsynth's writer: PLY models parsed here, poses
applied as p_c = R_m2c p_m + t_m2c (mm, OpenCV camera: x right, y down, z forward), projected
with cam_K; masks and depth read with Pillow, arsynth's EXR depth with OpenEXR, COCO RLE with
pycocotools. Checks:

- models: models_info.json's min/size are the PLY's vertex bounds; the diameter is at least
  the farthest pair found and at most the box diagonal;
- poses: the model's box (from models_info) projected with cam_K lands on arsynth's labelled
  keypoints, vertex by vertex in DESIGN.md's order (the object's +x, +y up, +z toe are BOP's
  +x, +z, -y, as the README's BOP section says), its up axis is the labels' up; the model's
  vertices project onto the object's `mask`; visible depth lies within the posed model's range;
- cameras: cam_R_w2c / cam_t_w2c agree with arsynth's world_from_camera;
- masks: every mask_visib is arsynth's instance mask of that object; mask contains mask_visib
  and has the pixels arsynth's visibility says the object covers alone; a silhouette counted
  past the image edge has its bbox_obj reach past it;
  px_count_visib, px_count_all, px_count_valid, visib_fract, bbox_visib and bbox_obj as the
  document defines them (boxes as bop_toolkit's calc_2d_bbox: x, y, x_max - x_min, y_max - y_min);
- depth: mm = value x depth_scale agrees with arsynth's EXR depth within half a step;
- COCO: each annotation's RLE decodes to an instance's mask_visib.

Usage: read_bop.py DATASET   (prints a JSON summary; exits non-zero on the first violation)
"""

import json
import os
import sys

import numpy as np
import OpenEXR
from PIL import Image
from pycocotools import mask as coco_mask

PLY_TYPES = {
    "char": "i1", "uchar": "u1", "short": "<i2", "ushort": "<u2", "int": "<i4", "uint": "<u4",
    "float": "<f4", "double": "<f8", "int8": "i1", "uint8": "u1", "int32": "<i4", "uint32": "<u4",
    "float32": "<f4", "float64": "<f8",
}


def fail(message):
    raise SystemExit("BOP export check failed: " + message)


def read_ply(path):
    """Vertices (structured array) and triangles (n x 3) of a binary little-endian PLY."""
    data = open(path, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    if header[0] != "ply" or header[1] != "format binary_little_endian 1.0":
        fail(f"{path}: not a binary little-endian PLY: {header[:2]}")
    elements, current = [], None
    for line in header[2:]:
        words = line.split()
        if words[0] == "element":
            current = {"name": words[1], "count": int(words[2]), "props": []}
            elements.append(current)
        elif words[0] == "property":
            current["props"].append(words[1:])
    offset, out = end, {}
    for e in elements:
        if e["name"] == "vertex":
            dtype = np.dtype([(p[1], PLY_TYPES[p[0]]) for p in e["props"]])
            out["vertex"] = np.frombuffer(data, dtype, e["count"], offset)
            offset += dtype.itemsize * e["count"]
        elif e["name"] == "face":
            (kind, count_type, index_type, _name), = e["props"]
            if kind != "list":
                fail(f"{path}: face property is not a list")
            row = np.dtype([("n", PLY_TYPES[count_type]), ("i", PLY_TYPES[index_type], 3)])
            faces = np.frombuffer(data, row, e["count"], offset)
            if not (faces["n"] == 3).all():
                fail(f"{path}: faces that are not triangles")
            out["face"] = faces["i"]
            offset += row.itemsize * e["count"]
    if offset != len(data):
        fail(f"{path}: {len(data) - offset} bytes after the elements the header declares")
    return out["vertex"], out["face"]


def check_model(path, info):
    v, faces = read_ply(path)
    p = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64)
    n = np.stack([v["nx"], v["ny"], v["nz"]], 1)
    for c in ("red", "green", "blue"):
        if c not in v.dtype.names:
            fail(f"{path}: no vertex colour {c}")
    if faces.max() >= len(p):
        fail(f"{path}: a face indexes past the vertices")
    lengths = np.linalg.norm(n, axis=1)
    if not (np.abs(lengths[lengths > 0] - 1) < 1e-3).all():
        fail(f"{path}: normals are not unit length")
    lo, hi = p.min(0), p.max(0)
    for k, axis in enumerate("xyz"):
        if abs(info["min_" + axis] - lo[k]) > 1e-3 or abs(info["size_" + axis] - (hi[k] - lo[k])) > 1e-3:
            fail(f"{path}: models_info {axis} bounds {info['min_' + axis]}, {info['size_' + axis]} vs vertices {lo[k]}, {hi[k] - lo[k]}")
    if np.abs((lo + hi) / 2).max() > 1e-2:
        fail(f"{path}: the origin is not the box centre ({(lo + hi) / 2})")
    rng = np.random.default_rng(0)
    sample = p[rng.choice(len(p), min(len(p), 3000), replace=False)]
    farthest = 0.0
    for chunk in np.array_split(sample, 10):
        farthest = max(farthest, np.sqrt(((chunk[:, None, :] - sample[None, :, :]) ** 2).sum(-1)).max())
    if not (farthest - 1e-3 <= info["diameter"] <= np.linalg.norm(hi - lo) + 1e-3):
        fail(f"{path}: diameter {info['diameter']} outside [{farthest}, {np.linalg.norm(hi - lo)}]")
    return p, lo, hi


def bbox(mask):
    """bop_toolkit's calc_2d_bbox of a mask's pixels: x, y, x_max - x_min, y_max - y_min."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return [-1, -1, -1, -1]
    return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min()), int(ys.max() - ys.min())]


def read_exr_depth(path):
    with OpenEXR.File(path) as f:
        z = f.channels()["Z"].pixels
    return np.asarray(z, dtype=np.float64)


def opencv_from_arsynth():
    return np.diag([1.0, -1.0, -1.0])


def check_camera(cam, labels, where):
    world_from_camera = np.array(labels["camera"]["world_from_camera"], dtype=np.float64)
    camera_from_world = np.linalg.inv(world_from_camera)
    r = opencv_from_arsynth() @ camera_from_world[:3, :3]
    t = opencv_from_arsynth() @ camera_from_world[:3, 3] * 1000.0
    if np.abs(np.array(cam["cam_R_w2c"]).reshape(3, 3) - r).max() > 1e-9 or np.abs(np.array(cam["cam_t_w2c"]) - t).max() > 1e-6:
        fail(f"{where}: cam_R_w2c / cam_t_w2c disagree with the labels' world_from_camera")
    if np.abs(np.array(cam["cam_K"]).reshape(3, 3) - np.array(labels["camera"]["intrinsics"])).max() > 1e-12:
        fail(f"{where}: cam_K is not the labels' intrinsics")


# DESIGN.md's box vertex order: signs of the object's (x, y up, z toe) half-sizes.
BOX_SIGNS = [(-1, -1, -1), (-1, -1, 1), (-1, 1, -1), (-1, 1, 1), (1, -1, -1), (1, -1, 1), (1, 1, -1), (1, 1, 1)]


def box_corners(info):
    """The model box's vertices in DESIGN.md's order: the object's (x, y, z) is BOP's (x, z, -y)."""
    centre = np.array([info["min_x"] + info["size_x"] / 2, info["min_y"] + info["size_y"] / 2, info["min_z"] + info["size_z"] / 2])
    half = np.array([info["size_x"], info["size_y"], info["size_z"]]) / 2
    return np.array([centre + half * np.array([sx, -sz, sy]) for sx, sy, sz in BOX_SIGNS])


def project(K, p):
    uv = (K @ p.T).T
    return uv[:, :2] / uv[:, 2:3]


def check_instance(where, gt, info_entry, obj, model, K, ids, depth_mm, mask, visib, width, height, stats):
    r = np.array(gt["cam_R_m2c"]).reshape(3, 3)
    t = np.array(gt["cam_t_m2c"])
    if np.abs(r @ r.T - np.eye(3)).max() > 1e-9 or abs(np.linalg.det(r) - 1) > 1e-9:
        fail(f"{where}: cam_R_m2c is not a rotation")
    points, info = model
    # The box's centre and vertices land on arsynth's keypoints, in order.
    corners = box_corners(info) @ r.T + t
    labelled = np.array(obj["keypoints_2d"])
    if (corners[:, 2] > 0).all():
        centre = project(K, t[None, :])[0]
        if np.abs(centre - labelled[0]).max() > 0.05:
            fail(f"{where}: the model origin projects to {centre}, the labelled centre is {labelled[0]}")
        off = np.sqrt(((project(K, corners) - labelled[1:]) ** 2).sum(-1))
        if off.max() > 0.05:
            fail(f"{where}: model box vertex {int(off.argmax()) + 1} projects {off.max():.3f} px from its labelled keypoint")
        stats["keypoints_checked"] += 1
    # The model's up (+z) is the labelled object's up (its rotation's second column), in
    # OpenCV axes; its height is the labelled box's.
    up = opencv_from_arsynth() @ np.array(obj["rotation"])[:, 1]
    if np.abs(r[:, 2] - up).max() > 1e-9 or abs(info["size_z"] - obj["scale"][1] * 1000) > 1e-2:
        fail(f"{where}: the model's +z is not the object's up, or its height is not the box's")
    # The model's vertices project onto its silhouette (within a pixel of it).
    cam = points @ r.T + t
    front = cam[:, 2] > 0
    uv = project(K, cam[front])
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < width) & (uv[:, 1] >= 0) & (uv[:, 1] < height)
    px = np.floor(uv[inside]).astype(int)
    grown = mask.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            grown |= np.roll(np.roll(mask, dy, 0), dx, 1)
    on = grown[px[:, 1], px[:, 0]]
    if len(on) and on.mean() < 0.999:
        fail(f"{where}: only {on.mean():.4f} of the model's vertices in view project onto its mask")
    # Visible depth lies within the posed model's depth range.
    z = depth_mm[visib]
    if len(z) and (z.min() < cam[:, 2].min() - 1.0 or z.max() > cam[:, 2].max() + 1.0):
        fail(f"{where}: visible depth {z.min():.1f}–{z.max():.1f} mm outside the posed model's {cam[:, 2].min():.1f}–{cam[:, 2].max():.1f}")
    # Masks and counts.
    if not np.array_equal(visib, ids == obj["id"]):
        fail(f"{where}: mask_visib is not arsynth's instance mask of object {obj['id']}")
    if (visib & ~mask).any():
        fail(f"{where}: mask_visib has pixels outside mask")
    n_visib, n_mask = int(visib.sum()), int(mask.sum())
    if n_visib > 0 and abs(n_mask - n_visib / obj["visibility"]) > 0.5:
        fail(f"{where}: mask has {n_mask} pixels; arsynth's labels say the object alone covers {n_visib / obj['visibility']:.1f}")
    e = info_entry
    if e["px_count_visib"] != n_visib or n_visib != obj["pixels"]:
        fail(f"{where}: px_count_visib {e['px_count_visib']}, mask_visib {n_visib}, labels {obj['pixels']}")
    if obj["truncated"]:
        if e["px_count_all"] < n_mask:
            fail(f"{where}: px_count_all {e['px_count_all']} below the in-image silhouette {n_mask}")
        if e["px_count_all"] > n_mask:
            stats["truncated"] += 1
            x, y, w, h = e["bbox_obj"]
            if n_visib > 0 and not (x < 0 or y < 0 or x + w >= width or y + h >= height):
                fail(f"{where}: px_count_all counts pixels past the image, but bbox_obj {e['bbox_obj']} stays inside it")
    elif e["px_count_all"] != n_mask:
        fail(f"{where}: px_count_all {e['px_count_all']}, mask {n_mask} (not truncated)")
    if abs(e["visib_fract"] - (n_visib / e["px_count_all"] if e["px_count_all"] else 0.0)) > 1e-12:
        fail(f"{where}: visib_fract {e['visib_fract']} is not px_count_visib / px_count_all")
    if e["px_count_valid"] != int((mask & (depth_mm > 0)).sum()):
        fail(f"{where}: px_count_valid {e['px_count_valid']}")
    if e["bbox_visib"] != bbox(visib):
        fail(f"{where}: bbox_visib {e['bbox_visib']} vs {bbox(visib)}")
    if n_visib > 0:
        x, y, w, h = e["bbox_obj"]
        mx, my, mw, mh = bbox(mask)
        if obj["truncated"]:
            if not (x <= mx and y <= my and x + w >= mx + mw and y + h >= my + mh):
                fail(f"{where}: bbox_obj {e['bbox_obj']} does not hold the mask's {bbox(mask)}")
        elif e["bbox_obj"] != bbox(mask):
            fail(f"{where}: bbox_obj {e['bbox_obj']} vs the mask's {bbox(mask)}")
    elif e["bbox_obj"] != [-1, -1, -1, -1]:
        fail(f"{where}: bbox_obj of an invisible object is {e['bbox_obj']}")
    stats["instances"] += 1
    stats["occluded"] += int(n_visib < n_mask)
    stats["fully_occluded"] += int(n_visib == 0)


def check_scene(dataset, bop, scene_info, objects, models, stats):
    folder = os.path.join(bop, scene_info["folder"])
    load = lambda name: json.load(open(os.path.join(folder, name)))
    cameras, gts, infos, coco = load("scene_camera.json"), load("scene_gt.json"), load("scene_gt_info.json"), load("scene_gt_coco.json")
    source = os.path.join(dataset, scene_info["scene"], scene_info["sequence"])
    if sorted(map(int, cameras)) != list(range(scene_info["images"])) or cameras.keys() != gts.keys() or gts.keys() != infos.keys():
        fail(f"{folder}: image ids of scene_camera / scene_gt / scene_gt_info differ or are not 0..{scene_info['images'] - 1}")
    visib_masks = {}
    for key in cameras:
        im = int(key)
        where = f"{scene_info['folder']} image {im}"
        labels = json.load(open(os.path.join(source, f"{im:06}.labels.json")))
        cam = cameras[key]
        check_camera(cam, labels, where)
        K = np.array(cam["cam_K"]).reshape(3, 3)
        width, height = labels["image"]["width"], labels["image"]["height"]
        ext = os.path.splitext(labels["image"]["file"])[1]
        if open(os.path.join(folder, "rgb", f"{im:06}{ext}"), "rb").read() != open(os.path.join(source, labels["image"]["file"]), "rb").read():
            fail(f"{where}: rgb is not the frame's image")
        depth = np.asarray(Image.open(os.path.join(folder, "depth", f"{im:06}.png")), dtype=np.float64)
        if depth.shape != (height, width):
            fail(f"{where}: depth is {depth.shape}")
        depth_mm = depth * cam["depth_scale"]
        exr_mm = read_exr_depth(os.path.join(source, f"{im:06}.depth.exr")) * 1000.0
        in_range = exr_mm <= 65535 * cam["depth_scale"]
        err = np.abs(depth_mm - exr_mm)[in_range]
        if err.max() > cam["depth_scale"] / 2 + 1e-3 or ((exr_mm == 0) != (depth == 0))[in_range].any():
            fail(f"{where}: depth differs from arsynth's EXR by up to {err.max():.4f} mm")
        stats["depth_error_mm"] = max(stats["depth_error_mm"], float(err.max()))
        ids = np.asarray(Image.open(os.path.join(source, f"{im:06}.mask.png")))
        if len(gts[key]) != len(labels["objects"]) or len(infos[key]) != len(labels["objects"]):
            fail(f"{where}: {len(gts[key])} ground-truth instances, {len(labels['objects'])} labelled objects")
        for g, (gt, obj) in enumerate(zip(gts[key], labels["objects"])):
            if objects[gt["obj_id"]]["mesh"] != obj["mesh"]:
                fail(f"{where} gt {g}: obj_id {gt['obj_id']} is {objects[gt['obj_id']]['mesh']}, the labels say {obj['mesh']}")
            mask = np.asarray(Image.open(os.path.join(folder, "mask", f"{im:06}_{g:06}.png"))) > 0
            visib = np.asarray(Image.open(os.path.join(folder, "mask_visib", f"{im:06}_{g:06}.png"))) > 0
            check_instance(f"{where} gt {g}", gt, infos[key][g], obj, models[gt["obj_id"]], K, ids, depth_mm, mask, visib, width, height, stats)
            visib_masks[(im, g)] = (gt["obj_id"], visib)
        stats["images"] += 1
    # COCO: one annotation per instance with visible pixels, its RLE that instance's mask_visib.
    matched = set()
    for a in coco["annotations"]:
        decoded = coco_mask.decode(a["segmentation"]).astype(bool)
        hit = [k for k, (obj_id, m) in visib_masks.items() if k[0] == a["image_id"] and obj_id == a["category_id"] and np.array_equal(m, decoded)]
        if not hit or int(decoded.sum()) != a["area"]:
            fail(f"{scene_info['folder']}: COCO annotation {a['id']} matches no instance's mask_visib")
        matched.add(hit[0])
    expected = {k for k, (_, m) in visib_masks.items() if m.any()}
    if matched != expected:
        fail(f"{scene_info['folder']}: COCO annotations cover {len(matched)} of {len(expected)} visible instances")
    stats["coco_annotations"] += len(coco["annotations"])


def main():
    dataset = sys.argv[1]
    bop = os.path.join(dataset, "bop")
    info = json.load(open(os.path.join(bop, "dataset_info.json")))
    camera = json.load(open(os.path.join(bop, "camera.json")))
    for key in ("cx", "cy", "fx", "fy", "width", "height", "depth_scale"):
        if key not in camera:
            fail(f"camera.json has no {key}")
    models_info = json.load(open(os.path.join(bop, "models", "models_info.json")))
    objects = {o["obj_id"]: o for o in info["objects"]}
    if sorted(map(int, models_info)) != sorted(objects):
        fail("models_info.json and dataset_info.json list different objects")
    models = {}
    for obj_id, o in objects.items():
        points, _, _ = check_model(os.path.join(bop, o["model"]), models_info[str(obj_id)])
        models[obj_id] = (points, models_info[str(obj_id)])
    stats = {"images": 0, "instances": 0, "occluded": 0, "fully_occluded": 0, "truncated": 0, "keypoints_checked": 0,
             "coco_annotations": 0, "depth_error_mm": 0.0, "models": len(models), "scenes": len(info["scenes"])}
    for scene_info in info["scenes"]:
        check_scene(dataset, bop, scene_info, objects, models, stats)
    print(json.dumps(stats))


if __name__ == "__main__":
    main()
