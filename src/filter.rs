//! Linear filters on premultiplied float RGBA layers (transparent outside), shared by the
//! Synthetic-2D blend modes and the Synthetic-3D camera effects.

/// A normalized Gaussian kernel of standard deviation `sigma`, radius ⌈3σ⌉.
pub(crate) fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let s: f32 = k.iter().sum();
    k.into_iter().map(|v| v / s).collect()
}

/// Separable convolution of a `w × h` layer with a symmetric 1D kernel, rows then columns;
/// zero outside the layer. With `active`, only those pixels are computed and the others are
/// left as they are: the caller vouches that the result is zero there (no non-zero pixel
/// within the kernel's reach).
pub(crate) fn convolve_separable(layer: &mut [[f32; 4]], w: usize, h: usize, kernel: &[f32], active: Option<&[bool]>) {
    let r = kernel.len() / 2;
    let mut tmp = vec![[0f32; 4]; layer.len()];
    for pass in 0..2 {
        let (src, dst): (&[[f32; 4]], &mut [[f32; 4]]) = if pass == 0 { (&*layer, &mut tmp) } else { (&tmp, &mut *layer) };
        let (lines, len, line_stride, px_stride) = if pass == 0 { (h, w, w, 1) } else { (w, h, 1, w) };
        for line in 0..lines {
            let base = line * line_stride;
            for i in 0..len {
                let at = base + i * px_stride;
                if active.is_some_and(|a| !a[at]) {
                    continue;
                }
                let (lo, hi) = (i.saturating_sub(r), (i + r + 1).min(len));
                let mut acc = [0f32; 4];
                for j in lo..hi {
                    let wk = kernel[j + r - i];
                    let s = src[base + j * px_stride];
                    for c in 0..4 {
                        acc[c] += wk * s[c];
                    }
                }
                dst[at] = acc;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_kernel_is_normalized_and_symmetric() {
        let k = gaussian_kernel(1.5);
        assert!((k.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert_eq!(k.len(), 11);
        assert!((k[0] - k[10]).abs() < 1e-9);
    }

    #[test]
    fn restricting_to_active_pixels_changes_nothing_where_it_is_allowed() {
        let (w, h) = (20, 12);
        let mut full = vec![[0f32; 4]; w * h];
        full[5 * w + 9] = [1.0, 0.5, 0.25, 1.0];
        full[6 * w + 10] = [0.2, 0.2, 0.2, 0.5];
        let k = gaussian_kernel(1.0);
        let reach = k.len() / 2;
        let active: Vec<bool> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                (x - 9).abs().max((y - 5).abs()) <= reach as i64 + 1
            })
            .collect();
        let mut restricted = full.clone();
        convolve_separable(&mut full, w, h, &k, None);
        convolve_separable(&mut restricted, w, h, &k, Some(&active));
        assert_eq!(full, restricted);
        assert!(full[5 * w + 9][3] > 0.0 && full[5 * w + 9][3] < 1.0);
    }
}
