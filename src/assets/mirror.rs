//! A mesh's mirror image across its canonical yz plane (x → −x): the other foot's shoe from
//! one scan. Its own canonical frame is still +y up with the toe at +z and its box is the
//! same, so NOCS (p/‖d‖ + 0.5) at a point of the mirror image is the original's at the
//! mirrored point with x → 1 − x. Triangles are rewound to stay counter-clockwise seen from
//! outside; normal maps need nothing, the shader's tangent frame comes from screen-space
//! derivatives of what it draws.

use super::resting::RestingPose;
use super::MeshAsset;
use glam::DVec3;

/// x → −x, the mirror in the canonical frame.
pub(crate) const FLIP: DVec3 = DVec3::new(-1.0, 1.0, 1.0);

/// The mirror image of `asset`, its levels of detail and resting poses with it.
pub(crate) fn mirror(mut asset: MeshAsset) -> MeshAsset {
    for p in &mut asset.primitives {
        for v in &mut p.vertices {
            v.position[0] = -v.position[0];
            v.normal[0] = -v.normal[0];
        }
        rewind(&mut p.indices);
    }
    for level in &mut asset.detail {
        level.indices.iter_mut().for_each(|i| rewind(i));
    }
    asset.centre_of_mass *= FLIP;
    asset.resting = asset.resting.iter().map(mirror_pose).collect();
    asset.foot = asset.foot.map(|f| f.other());
    asset.mirrored = !asset.mirrored;
    asset
}

/// A resting pose of the mesh, mirrored with it.
pub(crate) fn mirror_pose(p: &RestingPose) -> RestingPose {
    RestingPose { down: p.down * FLIP, ..p.clone() }
}

/// Reverses each triangle's winding (a mirror turns counter-clockwise into clockwise).
fn rewind(indices: &mut [u32]) {
    for t in indices.chunks_exact_mut(3) {
        t.swap(1, 2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Foot, MeshOverrides};

    #[test]
    fn the_mirror_image_is_rewound_outward_with_its_poses_and_foot_turned() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("meshes/procedural-shoe/shoe.obj");
        let o = MeshOverrides { foot: Some(Foot::Left), ..Default::default() };
        let shoe = crate::assets::load_mesh(&path, &o).unwrap();
        let m = mirror(shoe.clone());
        assert_eq!((m.foot, m.mirrored), (Some(Foot::Right), true));
        assert_eq!(m.box_size, shoe.box_size);
        // Every triangle's geometric normal points the way its mirrored vertex normals do,
        // as the original's did: the winding stays outward.
        let outward = |a: &MeshAsset| {
            let p = &a.primitives[0];
            let agree = p.indices.chunks_exact(3).filter(|t| {
                let v = |i: u32| glam::Vec3::from_array(p.vertices[i as usize].position);
                let n = (v(t[1]) - v(t[0])).cross(v(t[2]) - v(t[0]));
                let normal: glam::Vec3 = t.iter().map(|&i| glam::Vec3::from_array(p.vertices[i as usize].normal)).sum();
                n.dot(normal) > 0.0
            });
            agree.count() as f64 / (p.indices.len() / 3) as f64
        };
        assert!(outward(&shoe) > 0.95 && (outward(&m) - outward(&shoe)).abs() < 1e-12, "{} {}", outward(&shoe), outward(&m));
        let (a, b) = (&shoe.primitives[0].vertices[7], &m.primitives[0].vertices[7]);
        assert_eq!([-a.position[0], a.position[1], a.position[2]], b.position);
        assert_eq!(m.resting.len(), shoe.resting.len());
        for (p, q) in shoe.resting.iter().zip(&m.resting) {
            assert_eq!((q.down, q.depth, q.probability), (p.down * FLIP, p.depth, p.probability));
        }
        assert_eq!(mirror(m).primitives[0].indices, shoe.primitives[0].indices, "twice is the original");
    }
}
