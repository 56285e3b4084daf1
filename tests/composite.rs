//! `arsynth composite` run as a user would: masks recomputed here from each cut-out's alpha
//! and the recorded transform, occlusion bookkeeping, COCO read back by pycocotools, bad
//! cut-outs rejected with their reasons, determinism, clear errors.

mod common;
use common::*;
use image::{Rgba, RgbaImage};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// A soft-edged elliptical "shoe" cut-out with some texture.
fn composite(dir: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let (cut, dis, bg) = composite_inputs(dir);
    let cfg = dir.join("composite.toml");
    write(
        &cfg,
        r#"
        objects = [2, 4]
        distractors = [1, 1]
        min_visibility = 0.3
        [categories]
        sneakers = "shoe"
        "#,
    );
    let mut args = vec![
        "composite",
        "--quiet",
        "--cutouts",
        cut.to_str().unwrap(),
        "--backgrounds",
        bg.to_str().unwrap(),
        "--distractors",
        dis.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    arsynth(&args)
}

/// Bilinear alpha at cut-out point (x, y), pixel centres at i + 0.5, transparent outside.
fn alpha(img: &RgbaImage, x: f64, y: f64) -> f64 {
    let (fx, fy) = (x - 0.5, y - 0.5);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (ax, ay) = (fx - x0, fy - y0);
    let get = |x: f64, y: f64| {
        if x < 0.0 || y < 0.0 || x >= img.width() as f64 || y >= img.height() as f64 {
            0.0
        } else {
            img.get_pixel(x as u32, y as u32).0[3] as f64 / 255.0
        }
    };
    (get(x0, y0) * (1.0 - ax) + get(x0 + 1.0, y0) * ax) * (1.0 - ay) + (get(x0, y0 + 1.0) * (1.0 - ax) + get(x0 + 1.0, y0 + 1.0) * ax) * ay
}

/// The alpha every pixel centre gets from a paste, by inverting its recorded affine.
fn paste_alpha(paste: &Value, cutout: &RgbaImage, w: usize, h: usize) -> Vec<f64> {
    let t = &paste["image_from_cutout"];
    let (a, b, c, d) = (f(&t["linear"][0][0]), f(&t["linear"][0][1]), f(&t["linear"][1][0]), f(&t["linear"][1][1]));
    let (ox, oy) = (f(&t["offset"][0]), f(&t["offset"][1]));
    let det = a * d - b * c;
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let (qx, qy) = (x as f64 + 0.5 - ox, y as f64 + 0.5 - oy);
            let (px, py) = ((d * qx - b * qy) / det, (-c * qx + a * qy) / det);
            out[y * w + x] = alpha(cutout, px, py);
        }
    }
    out
}

#[test]
fn masks_and_occlusion_match_an_independent_recomputation() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    assert_ok(&composite(dir.path(), &out, &["--count", "12", "--blend", "all"]));
    // Labels name inputs relative to the roots the manifest records (a dataset that moves
    // stays valid): only the roots are absolute.
    let manifest = json(&out.join("manifest.json"));
    let root = |key: &str| std::path::PathBuf::from(manifest[key].as_str().unwrap());
    assert!(root("cutouts").is_absolute() && root("backgrounds").is_absolute(), "{manifest}");
    let mut checked_objects = 0;
    let mut occluded = 0;
    for i in 0..12 {
        let labels = json(&out.join(format!("{i:06}.labels.json")));
        let (w, h) = (f(&labels["image"]["width"]) as usize, f(&labels["image"]["height"]) as usize);
        assert_eq!((w, h), (640, 480));
        let (mw, mh, mask) = arsynth::dataset::read_mask(&out.join(format!("{i:06}.mask.png"))).unwrap();
        assert_eq!((mw as usize, mh as usize), (w, h));
        // Every paste in its recorded order; later ones cover earlier ones, distractors are 0.
        let mut layers: Vec<(u64, Option<u64>, Value, std::path::PathBuf)> = vec![];
        for o in labels["objects"].as_array().unwrap() {
            layers.push((
                o["paste"]["order"].as_u64().unwrap(),
                Some(o["id"].as_u64().unwrap()),
                o["paste"].clone(),
                root("cutouts").join(o["cutout"].as_str().unwrap()),
            ));
        }
        for d in labels["distractors"].as_array().unwrap() {
            layers.push((
                d["paste"]["order"].as_u64().unwrap(),
                None,
                d["paste"].clone(),
                root("distractors").join(d["cutout"].as_str().unwrap()),
            ));
        }
        let background = labels["frame"]["background"].as_str().unwrap();
        assert!(!background.starts_with('/') && root("backgrounds").join(background).is_file(), "{background}");
        layers.sort_by_key(|l| l.0);
        let mut expected = vec![0u16; w * h];
        let mut ambiguous = vec![false; w * h];
        let mut full: Vec<(u64, usize)> = vec![];
        for (_, id, paste, file) in &layers {
            let cut = image::open(file).unwrap().to_rgba8();
            let a = paste_alpha(paste, &cut, w, h);
            let mut n = 0;
            for p in 0..w * h {
                if (a[p] - 0.5).abs() < 1e-4 {
                    ambiguous[p] = true;
                }
                if a[p] >= 0.5 {
                    expected[p] = id.map_or(0, |v| v as u16);
                    n += 1;
                }
            }
            if let Some(id) = id {
                full.push((*id, n));
            }
        }
        let wrong = (0..w * h).filter(|&p| mask[p] != expected[p] && !ambiguous[p]).count();
        assert_eq!(wrong, 0, "composite {i}: {wrong} mask pixels differ from the recomputation");
        for o in labels["objects"].as_array().unwrap() {
            let id = o["id"].as_u64().unwrap();
            let visible = mask.iter().filter(|&&v| v as u64 == id).count();
            let alone = full.iter().find(|f| f.0 == id).unwrap().1;
            assert_eq!(o["pixels"].as_u64().unwrap() as usize, visible);
            assert!((o["full_pixels"].as_u64().unwrap() as i64 - alone as i64).abs() <= 2, "{o}");
            let vis = f(&o["visibility"]);
            assert!((vis - visible as f64 / alone as f64).abs() < 0.01);
            assert!(vis >= 0.3 - 1e-9, "objects covered beyond min_visibility are dropped: {vis}");
            if vis < 1.0 {
                occluded += 1;
            }
            checked_objects += 1;
        }
        // Ids are 1..n in paste order; the semantic mask maps them to categories.
        let ids: Vec<u64> = labels["objects"].as_array().unwrap().iter().map(|o| o["id"].as_u64().unwrap()).collect();
        assert_eq!(ids, (1..=ids.len() as u64).collect::<Vec<_>>());
        let sem = image::open(out.join(format!("{i:06}.semantic.png"))).unwrap().to_luma8();
        let cats = ["boots", "shoe"];
        for o in labels["objects"].as_array().unwrap() {
            let want = cats.iter().position(|c| *c == o["category"].as_str().unwrap()).unwrap() as u8 + 1;
            let id = o["id"].as_u64().unwrap() as u16;
            assert!(mask.iter().zip(sem.as_raw()).filter(|(m, _)| **m == id).all(|(_, s)| *s == want));
        }
        assert_eq!(labels["images"].as_array().unwrap().len(), 5, "blend = all renders each mode");
    }
    assert!(checked_objects >= 24);
    assert!(occluded > 0, "the test should exercise occlusion");
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(manifest["counts"]["images"], 60);
}

/// Bilinear colour at cut-out point (x, y), as `alpha` samples.
fn colour(img: &RgbaImage, x: f64, y: f64) -> [f64; 3] {
    let (fx, fy) = (x - 0.5, y - 0.5);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (ax, ay) = (fx - x0, fy - y0);
    let get = |x: f64, y: f64| img.get_pixel((x.max(0.0) as u32).min(img.width() - 1), (y.max(0.0) as u32).min(img.height() - 1)).0;
    std::array::from_fn(|c| {
        let g = |x, y| get(x, y)[c] as f64;
        (g(x0, y0) * (1.0 - ax) + g(x0 + 1.0, y0) * ax) * (1.0 - ay) + (g(x0, y0 + 1.0) * (1.0 - ax) + g(x0 + 1.0, y0 + 1.0) * ax) * ay
    })
}

/// The blend modes' pixels, end to end: far from every paste all five images are the same
/// background; inside an object (its alpha 1 all around, nothing over it) `none`, `gaussian`
/// and `box` show the cut-out's own colour (sampled here through the recorded affine), and
/// `poisson` its gradients (stripes 40 levels deep on a smooth background: a blend that
/// writes nothing, or writes the background, fails).
#[test]
fn every_blend_mode_draws_the_objects_and_only_around_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = dir.path().join("png.toml");
    write(&cfg, "objects = [2, 3]\ndistractors = [0, 0]\nmin_visibility = 0.3\nrgb_format = \"png\"\n[categories]\nsneakers = \"shoe\"\n");
    assert_ok(&composite(dir.path(), &out, &["--count", "4", "--blend", "all", "--config", cfg.to_str().unwrap()]));
    let manifest = json(&out.join("manifest.json"));
    let root = std::path::PathBuf::from(manifest["cutouts"].as_str().unwrap());
    let (mut interior, mut far) = (0usize, 0usize);
    for i in 0..4 {
        let labels = json(&out.join(format!("{i:06}.labels.json")));
        let (w, h) = (640usize, 480usize);
        let image = |mode: &str| image::open(out.join(format!("{i:06}.{mode}.rgb.png"))).unwrap().to_rgb8();
        let modes: Vec<(&str, image::RgbImage)> = ["none", "gaussian", "box", "motion", "poisson"].iter().map(|m| (*m, image(m))).collect();
        let mut objects: Vec<&Value> = labels["objects"].as_array().unwrap().iter().collect();
        objects.sort_by_key(|o| o["paste"]["order"].as_u64().unwrap());
        let alphas: Vec<(Vec<f64>, RgbaImage)> = objects
            .iter()
            .map(|o| {
                let cut = image::open(root.join(o["cutout"].as_str().unwrap())).unwrap().to_rgba8();
                (paste_alpha(&o["paste"], &cut, w, h), cut)
            })
            .collect();
        let any_near = |x: usize, y: usize, r: usize| {
            (y.saturating_sub(r)..(y + r + 1).min(h))
                .any(|yy| (x.saturating_sub(r)..(x + r + 1).min(w)).any(|xx| alphas.iter().any(|a| a.0[yy * w + xx] > 0.0)))
        };
        for y in (0..h).step_by(3) {
            for x in (0..w).step_by(3) {
                if !any_near(x, y, 12) {
                    let p = modes[0].1.get_pixel(x as u32, y as u32);
                    assert!(
                        modes.iter().all(|(_, m)| m.get_pixel(x as u32, y as u32) == p),
                        "composite {i} ({x}, {y}): the modes differ far from every paste"
                    );
                    far += 1;
                }
            }
        }
        // Interior pixels of the topmost object there, 4 px from its edge and from any later paste.
        let (mut sharp_error, mut n, mut grad) = (0.0, 0usize, (0.0, 0.0, 0.0));
        for (k, (a, cut)) in alphas.iter().enumerate() {
            let t = &objects[k]["paste"]["image_from_cutout"];
            let (la, lb, lc, ld) = (f(&t["linear"][0][0]), f(&t["linear"][0][1]), f(&t["linear"][1][0]), f(&t["linear"][1][1]));
            let (ox, oy) = (f(&t["offset"][0]), f(&t["offset"][1]));
            let det = la * ld - lb * lc;
            for y in (5..h - 5).step_by(2) {
                for x in (5..w - 5).step_by(2) {
                    let inner = (y - 4..=y + 4).all(|yy| {
                        (x - 4..=x + 4).all(|xx| a[yy * w + xx] >= 1.0 - 1e-9 && alphas[k + 1..].iter().all(|b| b.0[yy * w + xx] == 0.0))
                    });
                    if !inner {
                        continue;
                    }
                    let (qx, qy) = (x as f64 + 0.5 - ox, y as f64 + 0.5 - oy);
                    let want = colour(cut, (ld * qx - lb * qy) / det, (-lc * qx + la * qy) / det);
                    for (_, m) in &modes[..3] {
                        let got = m.get_pixel(x as u32, y as u32).0;
                        sharp_error += (0..3).map(|c| (got[c] as f64 - want[c]).abs()).sum::<f64>() / 3.0;
                    }
                    // Horizontal gradients of poisson against none's.
                    let g = |m: &image::RgbImage, c: usize| {
                        m.get_pixel(x as u32 + 1, y as u32).0[c] as f64 - m.get_pixel(x as u32 - 1, y as u32).0[c] as f64
                    };
                    for c in [0, 2] {
                        let (gn, gp) = (g(&modes[0].1, c), g(&modes[4].1, c));
                        grad = (grad.0 + gn * gp, grad.1 + gn * gn, grad.2 + gp * gp);
                    }
                    n += 1;
                }
            }
        }
        assert!(n > 100, "composite {i}: only {n} interior pixels");
        let mean = sharp_error / (3 * n) as f64;
        assert!(mean < 3.0, "composite {i}: none/gaussian/box inside the objects are {mean:.1} levels from the cut-outs' colours");
        let correlation = grad.0 / (grad.1 * grad.2).sqrt();
        assert!(correlation > 0.9, "composite {i}: poisson's gradients inside the objects correlate {correlation:.2} with the cut-outs'");
        interior += n;
    }
    assert!(far > 1000 && interior > 400, "{far} far pixels, {interior} interior pixels checked");
}

/// pycocotools reads coco.json and each RLE decodes to exactly the written mask.
#[test]
#[ignore = "needs python3 with pycocotools and numpy"]
fn coco_json_loads_with_pycocotools_and_decodes_to_the_masks() {
    require_python("pycocotools.coco, numpy", "pip install pycocotools numpy");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    assert_ok(&composite(dir.path(), &out, &["--count", "6", "--blend", "gaussian"]));
    let decoded = dir.path().join("decoded");
    std::fs::create_dir_all(&decoded).unwrap();
    let script = r#"
import sys, json, numpy as np
from pycocotools.coco import COCO
from pycocotools import mask as M
coco = COCO(sys.argv[1])
assert len(coco.getImgIds()) > 0 and len(coco.getCatIds()) == 2
for ann in coco.loadAnns(coco.getAnnIds()):
    m = coco.annToMask(ann)
    img = coco.loadImgs(ann["image_id"])[0]
    assert m.shape == (img["height"], img["width"])
    assert int(m.sum()) == ann["area"], (m.sum(), ann["area"])
    assert [float(v) for v in M.toBbox(ann["segmentation"])] == ann["bbox"], (M.toBbox(ann["segmentation"]), ann["bbox"])
    assert ann["iscrowd"] == 0
    np.save(f"{sys.argv[2]}/{ann['id']}.npy", np.ascontiguousarray(m))
print("ok", len(coco.getAnnIds()))
"#;
    let o =
        Command::new("python3").args(["-c", script, out.join("coco.json").to_str().unwrap(), decoded.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "pycocotools: {}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let coco = json(&out.join("coco.json"));
    let images: std::collections::HashMap<u64, String> = coco["images"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| (i["id"].as_u64().unwrap(), i["file_name"].as_str().unwrap().to_string()))
        .collect();
    let mut n = 0;
    for ann in coco["annotations"].as_array().unwrap() {
        let file = &images[&ann["image_id"].as_u64().unwrap()];
        let stem = &file[..6];
        let (_, _, mask) = arsynth::dataset::read_mask(&out.join(format!("{stem}.mask.png"))).unwrap();
        let labels = json(&out.join(format!("{stem}.labels.json")));
        // Annotations of an image are its objects in id order.
        let ids: Vec<u64> = labels["objects"].as_array().unwrap().iter().map(|o| o["id"].as_u64().unwrap()).collect();
        let first = coco["annotations"].as_array().unwrap().iter().position(|a| a["image_id"] == ann["image_id"]).unwrap();
        let k = coco["annotations"].as_array().unwrap().iter().position(|a| a["id"] == ann["id"]).unwrap() - first;
        let id = ids[k] as u16;
        let f = npyz::NpyFile::new(std::fs::File::open(decoded.join(format!("{}.npy", ann["id"]))).unwrap()).unwrap();
        let m: Vec<u8> = f.into_vec().unwrap();
        assert!(m.iter().zip(&mask).all(|(a, b)| (*a == 1) == (*b == id)), "annotation {} does not decode to mask id {id}", ann["id"]);
        n += 1;
    }
    assert!(n >= 6);
}

#[test]
fn bad_cutouts_are_rejected_with_their_reasons() {
    let dir = tempfile::tempdir().unwrap();
    let (cut, _, bg) = composite_inputs(dir.path());
    // An opaque JPEG renamed .png, a 3×3 image, a fully transparent image, an unreadable file.
    let jpg = image::RgbImage::from_pixel(64, 64, image::Rgb([120, 30, 30]));
    jpg.save_with_format(cut.join("sneakers/opaque.png"), image::ImageFormat::Jpeg).unwrap();
    RgbaImage::from_pixel(3, 3, Rgba([1, 2, 3, 255])).save(cut.join("sneakers/tiny.png")).unwrap();
    RgbaImage::new(64, 64).save(cut.join("sneakers/empty.png")).unwrap();
    std::fs::write(cut.join("sneakers/broken.png"), b"\x89PNG garbage").unwrap();
    let out = dir.path().join("out");
    let o = arsynth(&[
        "composite",
        "--quiet",
        "--cutouts",
        cut.to_str().unwrap(),
        "--backgrounds",
        bg.to_str().unwrap(),
        "--count",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&o);
    let rejected = json(&out.join("rejected.json"));
    let reason = |name: &str| {
        rejected
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["file"].as_str().unwrap().ends_with(name))
            .map(|r| r["reason"].as_str().unwrap().to_string())
    };
    assert_eq!(reason("opaque.png").as_deref(), Some("no_alpha"));
    assert_eq!(reason("tiny.png").as_deref(), Some("too_small"));
    assert_eq!(reason("empty.png").as_deref(), Some("nearly_empty"));
    assert_eq!(reason("broken.png").as_deref(), Some("unreadable"));
    assert_eq!(rejected.as_array().unwrap().len(), 4, "the good cut-outs pass: {rejected:#}");
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(manifest["counts"]["cutouts_rejected"], 4);
    assert_eq!(manifest["counts"]["cutouts_accepted"], 3);
    assert_eq!(manifest["rejected_by_reason"]["no_alpha"], 1);
    assert!(stderr(&o).contains("opaque.png"), "rejections are reported as they happen");
}

#[test]
fn same_seed_same_bytes_whatever_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    assert_ok(&composite(dir.path(), &a, &["--count", "8", "--threads", "1", "--blend", "all"]));
    assert_ok(&composite(dir.path(), &b, &["--count", "8", "--threads", "4", "--blend", "all"]));
    let (fa, fb) = (dataset_files(&a), dataset_files(&b));
    assert_eq!(fa.len(), fb.len());
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(x.strip_prefix(&a).unwrap(), y.strip_prefix(&b).unwrap());
        assert!(std::fs::read(x).unwrap() == std::fs::read(y).unwrap(), "{} differs", x.display());
    }
    let c = dir.path().join("c");
    assert_ok(&composite(dir.path(), &c, &["--count", "8", "--seed", "3"]));
    assert_ne!(std::fs::read(a.join("000000.mask.png")).unwrap(), std::fs::read(c.join("000000.mask.png")).unwrap());
}

#[test]
fn bad_inputs_fail_clearly_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (cut, _, bg) = composite_inputs(dir.path());
    let out = dir.path().join("out");
    let run = |cut: &Path, bg: &Path, extra: &[&str]| {
        let mut args = vec![
            "composite",
            "--quiet",
            "--cutouts",
            cut.to_str().unwrap(),
            "--backgrounds",
            bg.to_str().unwrap(),
            "--count",
            "2",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        arsynth(&args)
    };
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = run(&empty, &bg, &[]);
    assert!(!o.status.success() && stderr(&o).contains("no cut-outs"), "{}", stderr(&o));
    let o = run(&cut, &empty, &[]);
    assert!(!o.status.success() && stderr(&o).contains("no background photos"), "{}", stderr(&o));
    let badbg = dir.path().join("badbg");
    std::fs::create_dir_all(&badbg).unwrap();
    std::fs::write(badbg.join("photo.jpg"), b"not a jpeg").unwrap();
    let o = run(&cut, &badbg, &[]);
    assert!(!o.status.success() && stderr(&o).contains("photo.jpg"), "{}", stderr(&o));
    let cfg = dir.path().join("typo.toml");
    write(
        &cfg,
        r#"
        objekts = [1, 2]
        "#,
    );
    let o = run(&cut, &bg, &["--config", cfg.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("typo.toml") && stderr(&o).contains("objekts"), "{}", stderr(&o));
    write(
        &cfg,
        r#"
        scale = [2.0, 0.5]
        "#,
    );
    let o = run(&cut, &bg, &["--config", cfg.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("scale"), "{}", stderr(&o));
    assert!(!out.join("manifest.json").exists() && !out.join("coco.json").exists());
}

#[test]
#[ignore = "needs ../shared"]
fn runs_on_the_shared_cutouts_and_backgrounds() {
    let shared = shared();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = arsynth(&[
        "composite",
        "--quiet",
        "--cutouts",
        shared.join("assets/cutouts").to_str().unwrap(),
        "--backgrounds",
        shared.join("assets/backgrounds").to_str().unwrap(),
        "--count",
        "10",
        "--blend",
        "all",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&o);
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(manifest["counts"]["cutouts_rejected"], 0, "the shared cut-outs are clean");
    assert_eq!(manifest["counts"]["images"], 50);
    assert!(manifest["attributions"].to_string().contains("CC BY"), "the cut-outs' licence reaches the manifest");
    let coco = json(&out.join("coco.json"));
    assert!(coco["annotations"].as_array().unwrap().len() >= 10 * 5);
}

/// A PNG whose header says 40000×40000 (a decompression bomb): header, one IDAT, IEND.
fn bomb_png(path: &Path) {
    let chunk = |kind: &[u8], data: &[u8]| -> Vec<u8> {
        let mut c = (data.len() as u32).to_be_bytes().to_vec();
        c.extend_from_slice(kind);
        c.extend_from_slice(data);
        let mut h = crc32fast_png(kind, data).to_be_bytes().to_vec();
        c.append(&mut h);
        c
    };
    let mut ihdr = 40000u32.to_be_bytes().to_vec();
    ihdr.extend(40000u32.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(chunk(b"IHDR", &ihdr));
    png.extend(chunk(b"IDAT", &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]));
    png.extend(chunk(b"IEND", &[]));
    std::fs::write(path, png).unwrap();
}

/// PNG's CRC-32 (ISO-HDLC) over the chunk type and data.
fn crc32fast_png(kind: &[u8], data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in kind.iter().chain(data) {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

#[test]
fn bad_backgrounds_are_rejected_and_listed_never_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let (cut, _, bg) = composite_inputs(dir.path());
    bomb_png(&bg.join("bomb.png"));
    let good = std::fs::read(bg.join("one.png")).unwrap();
    std::fs::write(bg.join("cut-short.png"), &good[..good.len() / 2]).unwrap();
    std::fs::write(bg.join("garbage.jpg"), b"not a jpeg").unwrap();
    // Whole header and end marker, damaged image data between them.
    let mut damaged = good.clone();
    let idat = damaged.windows(4).position(|w| w == b"IDAT").unwrap();
    for b in &mut damaged[idat + 40..idat + 80] {
        *b ^= 0x5a;
    }
    std::fs::write(bg.join("damaged.png"), &damaged).unwrap();
    let out = dir.path().join("out");
    let o = arsynth(&[
        "composite",
        "--quiet",
        "--cutouts",
        cut.to_str().unwrap(),
        "--backgrounds",
        bg.to_str().unwrap(),
        "--count",
        "12",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&o);
    let rejected = json(&out.join("rejected.json"));
    let reason =
        |name: &str| rejected.as_array().unwrap().iter().find(|r| r["file"].as_str().unwrap().ends_with(name)).map(|r| r["reason"].clone());
    assert_eq!(reason("bomb.png"), Some("too_large".into()));
    assert_eq!(reason("cut-short.png"), Some("truncated".into()));
    assert_eq!(reason("garbage.jpg"), Some("unreadable".into()));
    assert_eq!(reason("damaged.png"), Some("unreadable".into()));
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(manifest["counts"]["backgrounds_rejected"], 4);
    for i in 0..12 {
        let labels = json(&out.join(format!("{i:06}.labels.json")));
        let used = labels["frame"]["background"].as_str().unwrap().to_string();
        assert!(used.ends_with("one.png") || used.ends_with("two.png"), "composite {i} drew {used}");
    }
}
