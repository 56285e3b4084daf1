//! Which way is the toe, once up is known. Front lies along the longer horizontal axis. Its
//! sign comes from the height profile when the two ends differ clearly (a sneaker's collar,
//! a boot's shaft, a high heel's raised seat are all at the heel end; only the last 45 % at
//! each end is compared, so a shaft that reaches past the middle does not blur it), else from
//! the width profile near the sole (the toe box is wider than the heel: flats, sandals).

use super::support::Surface;
use crate::conventions::Axis;

/// Ends whose top heights differ by at least this share of the taller differ clearly.
const HEIGHT_CONTRAST: f64 = 0.25;
/// Widths near the sole that differ by at least this share tell toe from heel.
const WIDTH_CONTRAST: f64 = 0.05;

/// The guessed front axis, why, and a warning when neither profile tells the ends apart.
pub(crate) struct FrontGuess {
    pub front: Axis,
    pub reason: String,
    pub warning: Option<String>,
}

/// What the two ends along the long axis look like: top height over the last 45 % at each
/// end, and width near the sole over a slab a quarter in from each end.
struct Ends {
    long: usize,
    top: [f64; 2],
    width: [f64; 2],
}

/// Index 0: the end at the long axis's negative side, 1: at its positive side.
fn ends(surface: &Surface, up: Axis) -> Ends {
    let upv = up.vector();
    let horizontal: Vec<usize> = (0..3).filter(|&i| i != up.index()).collect();
    let ext = surface.extent();
    let (long, across) =
        if ext[horizontal[0]] >= ext[horizontal[1]] { (horizontal[0], horizontal[1]) } else { (horizontal[1], horizontal[0]) };
    let mid = (surface.lo[long] + surface.hi[long]) * 0.5;
    let half = (ext[long] * 0.5).max(f64::MIN_POSITIVE);
    let floor = surface.lo.dot(upv).min(surface.hi.dot(upv));
    let height = ext[up.index()].max(f64::MIN_POSITIVE);
    let mut top = [0.0f64; 2];
    let mut span = [(f64::INFINITY, f64::NEG_INFINITY); 2];
    for p in surface.triangles.iter().flat_map(|t| t.corners) {
        let t = (p[long] - mid) / half;
        let end = usize::from(t > 0.0);
        let h = (p.dot(upv) - floor) / height;
        if t.abs() >= 0.55 {
            top[end] = top[end].max(h);
        }
        if (0.3..=0.7).contains(&t.abs()) && h <= 0.35 {
            span[end] = (span[end].0.min(p[across]), span[end].1.max(p[across]));
        }
    }
    let width = span.map(|(a, b)| (b - a).max(0.0));
    Ends { long, top, width }
}

fn contrast(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.max(b).max(f64::MIN_POSITIVE)
}

pub(crate) fn guess_front(surface: &Surface, up: Axis) -> FrontGuess {
    let e = ends(surface, up);
    let toward = |end: usize| Axis::from_index(e.long, end == 1);
    let wider = usize::from(e.width[1] > e.width[0]);
    let width_says = (contrast(e.width[0], e.width[1]) >= WIDTH_CONTRAST).then_some(wider);
    if contrast(e.top[0], e.top[1]) >= HEIGHT_CONTRAST {
        let heel = usize::from(e.top[1] > e.top[0]);
        let front = toward(1 - heel);
        let warning = (width_says == Some(heel)).then(|| {
            format!(
                "front is uncertain: the taller end ({}) is also the wider one near the sole; chose front = {}; set `front` in its sidecar to settle it",
                toward(heel).name(),
                front.name()
            )
        });
        let reason = format!("guess (heel end taller: {:.0} % vs {:.0} % of the height)", e.top[heel] * 100.0, e.top[1 - heel] * 100.0);
        return FrontGuess { front, reason, warning };
    }
    let reason = |toe: usize| {
        format!(
            "guess (ends of like height; toe box wider than the heel near the sole: {:.1} vs {:.1} cm)",
            e.width[toe] * 100.0,
            e.width[1 - toe] * 100.0
        )
    };
    match width_says {
        Some(toe) => FrontGuess { front: toward(toe), reason: reason(toe), warning: None },
        None => {
            let front = toward(wider);
            FrontGuess {
                front,
                reason: reason(wider),
                warning: Some(format!(
                    "front is ambiguous: both ends along {} have like heights and widths; chose front = {}; set `front` in its sidecar to settle it",
                    Axis::from_index(e.long, true).name().trim_start_matches('+'),
                    front.name()
                )),
            }
        }
    }
}
