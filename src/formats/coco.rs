//! COCO instances JSON with compressed RLE segmentations, byte-compatible with
//! pycocotools (`maskApi.c`: column-major runs starting with background, then
//! `rleToString`'s 6-bit characters with delta coding from the third count).

use serde::Serialize;

/// Run lengths of a row-major binary mask in COCO's column-major order, starting with a
/// (possibly empty) run of zeros.
pub fn rle_counts(mask: &[bool], width: usize, height: usize) -> Vec<u32> {
    let mut counts = vec![];
    let mut current = false;
    let mut run = 0u32;
    for x in 0..width {
        for y in 0..height {
            let v = mask[y * width + x];
            if v != current {
                counts.push(run);
                run = 0;
                current = v;
            }
            run += 1;
        }
    }
    counts.push(run);
    counts
}

/// pycocotools' `rleToString`.
pub fn rle_string(counts: &[u32]) -> String {
    let mut s = String::new();
    for i in 0..counts.len() {
        let mut x = counts[i] as i64;
        if i > 2 {
            x -= counts[i - 2] as i64;
        }
        loop {
            let mut c = (x & 0x1f) as u8;
            x >>= 5;
            let more = if c & 0x10 != 0 { x != -1 } else { x != 0 };
            if more {
                c |= 0x20;
            }
            s.push((c + 48) as char);
            if !more {
                break;
            }
        }
    }
    s
}

/// pycocotools' `rleFrString`, for tests and readers.
pub fn rle_from_string(s: &str) -> Vec<u32> {
    let bytes = s.as_bytes();
    let mut counts: Vec<u32> = vec![];
    let mut p = 0;
    while p < bytes.len() {
        let (mut x, mut k) = (0i64, 0);
        loop {
            let c = (bytes[p] - 48) as i64;
            x |= (c & 0x1f) << (5 * k);
            let more = c & 0x20 != 0;
            p += 1;
            k += 1;
            if !more {
                if c & 0x10 != 0 {
                    x |= -1i64 << (5 * k);
                }
                break;
            }
        }
        let m = counts.len();
        if m > 2 {
            x += counts[m - 2] as i64;
        }
        counts.push(x as u32);
    }
    counts
}

#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct Rle {
    pub size: [usize; 2],
    pub counts: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct Image {
    pub id: u64,
    pub file_name: String,
    pub width: u32,
    pub height: u32,
}

#[derive(Clone, Debug, Serialize)]
pub struct Annotation {
    pub id: u64,
    pub image_id: u64,
    pub category_id: u32,
    pub segmentation: Rle,
    pub area: u64,
    /// [x, y, width, height] in pixel edges.
    pub bbox: [f64; 4],
    pub iscrowd: u8,
}

#[derive(Clone, Debug, Serialize)]
pub struct Category {
    pub id: u32,
    pub name: String,
    pub supercategory: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct Dataset {
    pub info: serde_json::Value,
    pub images: Vec<Image>,
    pub annotations: Vec<Annotation>,
    pub categories: Vec<Category>,
}

/// The annotation of the pixels of `mask` equal to `value` (none when it has none); all of
/// them lie within `within` ([u0, v0, u1, v1] pixel edges; the whole image will do).
pub fn annotation(mask: &[u16], width: usize, height: usize, value: u16, within: [f64; 4]) -> Option<(Rle, u64, [f64; 4])> {
    let (mut x0, mut y0, mut x1, mut y1, mut area) = (usize::MAX, usize::MAX, 0, 0, 0u64);
    let clip = |v: f64, max: usize| (v.max(0.0) as usize).min(max);
    for y in clip(within[1], height)..clip(within[3], height) {
        for x in clip(within[0], width)..clip(within[2], width) {
            if mask[y * width + x] == value {
                (x0, y0, x1, y1, area) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y), area + 1);
            }
        }
    }
    if area == 0 {
        return None;
    }
    // Column-major runs; columns left and right of the box are all background.
    let mut counts = vec![];
    let mut current = false;
    let mut run = (x0 * height) as u32;
    for x in x0..=x1 {
        for y in 0..height {
            let v = mask[y * width + x] == value;
            if v != current {
                counts.push(run);
                run = 0;
                current = v;
            }
            run += 1;
        }
    }
    let trailing = ((width - 1 - x1) * height) as u32;
    if current {
        counts.push(run);
        if trailing > 0 {
            counts.push(trailing);
        }
    } else {
        counts.push(run + trailing);
    }
    let rle = Rle { size: [height, width], counts: rle_string(&counts) };
    Some((rle, area, [x0 as f64, y0 as f64, (x1 + 1 - x0) as f64, (y1 + 1 - y0) as f64]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_column_major_and_start_with_background() {
        // 3×2, row-major: [1 0 0 / 1 1 0]; columns: (1,1), (0,1), (0,0).
        let m = [true, false, false, true, true, false];
        assert_eq!(rle_counts(&m, 3, 2), vec![0, 2, 1, 1, 2]);
        assert_eq!(rle_counts(&[false; 4], 2, 2), vec![4]);
    }

    #[test]
    fn annotation_counts_equal_the_full_image_runs() {
        let (w, h) = (7, 5);
        let mask: Vec<u16> = (0..w * h)
            .map(|i| {
                if (i % 7 == 3 || i % 7 == 4) && i / 7 > 0 {
                    2
                } else if i == 0 {
                    1
                } else {
                    0
                }
            })
            .collect();
        // Value 1: pixel (0, 0); value 2: columns 3 and 4 of rows 1 to 4. Each with its tight
        // bbox [x, y, width, height], and a crop ([u0, v0, u1, v1]) around it, not the image.
        for (value, bbox, crop) in [(1u16, [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 1.0, 1.0]), (2, [3.0, 1.0, 2.0, 4.0], [2.5, 0.6, 5.2, 5.0])] {
            let binary: Vec<bool> = mask.iter().map(|&v| v == value).collect();
            let (rle, area, found) = annotation(&mask, w, h, value, [0.0, 0.0, w as f64, h as f64]).unwrap();
            assert_eq!(rle_from_string(&rle.counts), rle_counts(&binary, w, h));
            assert_eq!(area, binary.iter().filter(|b| **b).count() as u64);
            assert_eq!(found, bbox);
            let (cropped, cropped_area, cropped_bbox) = annotation(&mask, w, h, value, crop).unwrap();
            assert_eq!(
                (cropped.counts, cropped_area, cropped_bbox),
                (rle.counts, area, bbox),
                "the crop gives the whole image's annotation"
            );
        }
        // A crop that misses the pixels finds none.
        assert!(annotation(&mask, w, h, 2, [5.0, 0.0, 7.0, 5.0]).is_none());
        assert!(annotation(&mask, w, h, 3, [0.0, 0.0, w as f64, h as f64]).is_none());
    }

    #[test]
    fn string_round_trips_including_negative_deltas() {
        for counts in [vec![0, 2, 1, 1, 2], vec![307200], vec![5, 100, 3, 2, 90, 1, 4000, 17, 0, 1]] {
            let s = rle_string(&counts);
            assert!(s.bytes().all(|b| (48..48 + 64).contains(&b)));
            assert_eq!(rle_from_string(&s), counts);
        }
        // A value pycocotools encodes as "52" (x = 5 → '5', then 2 → '2').
        assert_eq!(rle_string(&[5, 2]), "52");
    }
}
