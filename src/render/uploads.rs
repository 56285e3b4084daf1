//! What lives on the GPU between frames: meshes (buffers, textures with mipmaps, material
//! bind groups, the shadow-casting proxy), shadow-catcher planes and environment maps.

use super::extents::MeshBounds;
use super::pipelines::Pipelines;
use super::GpuContext;
use crate::assets::{MeshAsset, Texture, Vertex};
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

/// Grid cells along a mesh's longest side for its shadow-casting proxy (~5 mm for a shoe).
const SHADOW_PROXY_CELLS: u32 = 48;
const ENV_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct MaterialUniform {
    base_color: [f32; 4],
    pbr: [f32; 4],
    has: [u32; 4],
}

/// One primitive's index range and materials.
pub(super) struct DrawRange {
    pub first: u32,
    pub count: u32,
    pub material: usize,
    pub variant_materials: Vec<Option<usize>>,
    pub double_sided: bool,
}

/// One level of detail: its primitives' index ranges, and how far its surface may lie from
/// the full mesh's (canonical units; 0 for the full mesh).
pub(super) struct DetailDraws {
    pub error: f32,
    pub ranges: Vec<DrawRange>,
}

pub(super) struct GpuMesh {
    pub vertex_buffer: wgpu::Buffer,
    /// The full mesh's triangles, then each coarser level's (`assets::detail`).
    pub index_buffer: wgpu::Buffer,
    /// Finest first: the full mesh, then its simplified copies, all on the same vertices.
    pub levels: Vec<DetailDraws>,
    /// One bind group per material, for the materials uploaded (see `add_materials`).
    pub materials: Vec<Option<wgpu::BindGroup>>,
    /// Per texture: `None` until a material that samples it is uploaded, then the texture,
    /// or `Some(None)` when it failed to decode.
    pub textures: Vec<Option<Option<wgpu::TextureView>>>,
    /// 1 / the box diagonal: NOCS scale.
    pub inv_diagonal: f32,
    pub bounds: MeshBounds,
    /// The coarse copy the shadow pass draws.
    pub shadow_proxy: Proxy,
    /// What its buffers and textures (with mips) hold, for the renderer's memory budget.
    pub bytes: u64,
}

impl GpuMesh {
    /// Triangles drawn at level of detail `level`.
    pub(super) fn triangles_at(&self, level: usize) -> u32 {
        self.levels[level].ranges.iter().map(|r| r.count / 3).sum()
    }
}

/// The uploaded meshes by handle; a removed mesh leaves its slot empty so handles stay valid.
#[derive(Default)]
pub(super) struct GpuMeshes(Vec<Option<GpuMesh>>);

impl GpuMeshes {
    pub(super) fn insert(&mut self, mesh: GpuMesh) -> usize {
        self.0.push(Some(mesh));
        self.0.len() - 1
    }

    /// Frees a mesh's buffers and textures (wgpu keeps them until frames in flight are done).
    pub(super) fn remove(&mut self, handle: usize) {
        if let Some(slot) = self.0.get_mut(handle) {
            *slot = None;
        }
    }

    pub(super) fn contains(&self, handle: usize) -> bool {
        self.0.get(handle).is_some_and(Option::is_some)
    }

    /// A mesh the request's validation found uploaded.
    pub(super) fn get(&self, handle: usize) -> &GpuMesh {
        self.0[handle].as_ref().expect("a mesh handle checked by validate()")
    }

    /// A mesh the caller uploaded and has not removed.
    pub(super) fn get_mut(&mut self, handle: usize) -> &mut GpuMesh {
        self.0[handle].as_mut().expect("a mesh handle not removed")
    }
}

pub(super) struct Proxy {
    pub vertex_buffer: wgpu::Buffer,
    pub index_buffer: wgpu::Buffer,
    pub count: u32,
}

pub(super) struct GpuPlane {
    pub vertex_buffer: wgpu::Buffer,
    pub index_buffer: wgpu::Buffer,
    pub count: u32,
}

/// An environment map: the camera bind group that samples it, and its mip count.
pub(super) struct GpuEnvironment {
    pub camera_group: wgpu::BindGroup,
    pub levels: u32,
}

/// 1×1 textures for materials without one: white, and a flat normal map.
pub(super) fn default_textures(ctx: &GpuContext) -> [wgpu::TextureView; 2] {
    let one = |name: &str, rgba: Vec<u8>| upload_texture(ctx, &Texture::from_pixels(name, 1, 1, vec![], false), &[(1, 1, rgba)]);
    [one("white", vec![255; 4]), one("flat normal", vec![128, 128, 255, 255])]
}

fn buffer(device: &wgpu::Device, label: &str, contents: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
}

/// Uploads a mesh: vertices, indices, and of its materials only `materials` (those the drawn
/// variants use) with the textures they sample (see `add_materials`): a scan with several
/// variants pays for the ones drawn.
pub(super) fn upload_mesh(
    ctx: &GpuContext,
    shared: &Pipelines,
    defaults: &[wgpu::TextureView; 2],
    mesh: &MeshAsset,
    materials: &[usize],
) -> (GpuMesh, Vec<String>) {
    let device = &ctx.device;
    let mut vertices = Vec::new();
    let mut indices: Vec<u32> = Vec::new();
    let mut ranges = Vec::new();
    for p in &mesh.primitives {
        let base = vertices.len() as u32;
        let first = indices.len() as u32;
        vertices.extend_from_slice(&p.vertices);
        indices.extend(p.indices.iter().map(|i| i + base));
        ranges.push(DrawRange {
            first,
            count: p.indices.len() as u32,
            material: p.material,
            variant_materials: p.variant_materials.clone(),
            double_sided: p.double_sided,
        });
    }
    // The full mesh has one range per primitive, in the primitives' order.
    let mut levels = vec![DetailDraws { error: 0.0, ranges }];
    for level in &mesh.detail {
        let mut ranges = Vec::new();
        let mut base = 0;
        for ((p, triangles), full) in mesh.primitives.iter().zip(&level.indices).zip(&levels[0].ranges) {
            let first = indices.len() as u32;
            indices.extend(triangles.iter().map(|i| i + base));
            base += p.vertices.len() as u32;
            if !triangles.is_empty() {
                ranges.push(DrawRange { first, count: triangles.len() as u32, variant_materials: full.variant_materials.clone(), ..*full });
            }
        }
        levels.push(DetailDraws { error: level.error, ranges });
    }
    let (proxy_positions, proxy_indices) = mesh.shadow_proxy(SHADOW_PROXY_CELLS);
    let proxy_vertices: Vec<Vertex> =
        proxy_positions.iter().map(|p| Vertex { position: p.to_array(), normal: [0.0, 1.0, 0.0], uv: [0.0; 2] }).collect();
    let bytes = (std::mem::size_of_val(vertices.as_slice()) + std::mem::size_of_val(indices.as_slice())) as u64;
    let mut gpu = GpuMesh {
        vertex_buffer: buffer(device, &mesh.id, bytemuck::cast_slice(&vertices), wgpu::BufferUsages::VERTEX),
        index_buffer: buffer(device, &mesh.id, bytemuck::cast_slice(&indices), wgpu::BufferUsages::INDEX),
        levels,
        materials: (0..mesh.materials.len()).map(|_| None).collect(),
        textures: vec![None; mesh.textures.len()],
        inv_diagonal: (1.0 / mesh.box_size.length()) as f32,
        bounds: MeshBounds::of(mesh.positions().collect()),
        shadow_proxy: Proxy {
            vertex_buffer: buffer(device, "shadow proxy", bytemuck::cast_slice(&proxy_vertices), wgpu::BufferUsages::VERTEX),
            index_buffer: buffer(device, "shadow proxy", bytemuck::cast_slice(&proxy_indices), wgpu::BufferUsages::INDEX),
            count: proxy_indices.len() as u32,
        },
        bytes,
    };
    let warnings = add_materials(ctx, shared, defaults, &mut gpu, mesh, materials);
    (gpu, warnings)
}

/// Adds `materials` that `gpu` (an upload of `mesh`) lacks, decoding the textures they sample
/// that it lacks (side by side: decoding and the mip chains are most of an upload); counts
/// them in `gpu.bytes`. A texture that fails to decode is left out (its material draws the
/// base colour, and it is not tried again) and named in the returned warnings.
pub(super) fn add_materials(
    ctx: &GpuContext,
    shared: &Pipelines,
    defaults: &[wgpu::TextureView; 2],
    gpu: &mut GpuMesh,
    mesh: &MeshAsset,
    materials: &[usize],
) -> Vec<String> {
    use rayon::prelude::*;
    let missing: Vec<usize> = materials.iter().copied().filter(|&m| gpu.materials[m].is_none()).collect();
    let wanted: Vec<usize> = mesh.textures_of(&missing).into_iter().filter(|&t| gpu.textures[t].is_none()).collect();
    let decoded: Vec<(usize, Result<MipChain, anyhow::Error>)> =
        wanted.par_iter().map(|&t| (t, mesh.textures[t].rgba().map(|rgba| mip_chain(&mesh.textures[t], rgba)))).collect();
    let mut warnings = Vec::new();
    for (t, chain) in decoded {
        gpu.textures[t] = Some(match chain {
            Ok(chain) => {
                gpu.bytes += chain.iter().map(|(_, _, level)| level.len() as u64).sum::<u64>();
                Some(upload_texture(ctx, &mesh.textures[t], &chain))
            }
            Err(e) => {
                warnings.push(format!("mesh {}: {e:#}; drawing that material with its base colour", mesh.path.display()));
                None
            }
        });
    }
    let textures: Vec<Option<wgpu::TextureView>> = gpu.textures.iter().map(|t| t.clone().flatten()).collect();
    for m in missing {
        gpu.materials[m] = Some(material_bind_group(&ctx.device, shared, defaults, &textures, &mesh.materials[m]));
    }
    warnings
}

fn material_bind_group(
    device: &wgpu::Device,
    shared: &Pipelines,
    defaults: &[wgpu::TextureView; 2],
    textures: &[Option<wgpu::TextureView>],
    m: &crate::assets::Material,
) -> wgpu::BindGroup {
    let present = |t: Option<usize>| t.and_then(|i| textures[i].as_ref());
    let params = MaterialUniform {
        base_color: m.base_color_factor,
        pbr: [m.metallic_factor, m.roughness_factor, m.normal_scale, m.occlusion_strength],
        has: [
            u32::from(present(m.metallic_roughness_texture).is_some()),
            u32::from(present(m.normal_texture).is_some()),
            u32::from(present(m.occlusion_texture).is_some()),
            0,
        ],
    };
    let uniform = buffer(device, &m.name, bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
    let [white, flat_normal] = defaults;
    let pick =
        |t: Option<usize>, fallback: &wgpu::TextureView| -> wgpu::TextureView { present(t).cloned().unwrap_or_else(|| fallback.clone()) };
    let views = [
        pick(m.base_color_texture, white),
        pick(m.metallic_roughness_texture, white),
        pick(m.normal_texture, flat_normal),
        pick(m.occlusion_texture, white),
    ];
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(&m.name),
        layout: &shared.material_layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&views[0]) },
            wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&views[1]) },
            wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&views[2]) },
            wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::TextureView(&views[3]) },
            wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::Sampler(&shared.material_sampler) },
        ],
    })
}

/// Uploads a shadow-catcher plane: a triangulated polygon in world coordinates with its unit normal.
pub(super) fn upload_plane(ctx: &GpuContext, positions: &[glam::DVec3], normal: glam::DVec3, triangles: &[[u32; 3]]) -> GpuPlane {
    let n = normal.as_vec3().to_array();
    let vertices: Vec<Vertex> = positions.iter().map(|p| Vertex { position: p.as_vec3().to_array(), normal: n, uv: [0.0; 2] }).collect();
    let indices: Vec<u32> = triangles.iter().flatten().copied().collect();
    GpuPlane {
        vertex_buffer: buffer(&ctx.device, "plane", bytemuck::cast_slice(&vertices), wgpu::BufferUsages::VERTEX),
        index_buffer: buffer(&ctx.device, "plane", bytemuck::cast_slice(&indices), wgpu::BufferUsages::INDEX),
        count: indices.len() as u32,
    }
}

/// Uploads an environment map (RGBA half mip chain, level 0 first) with the camera bind
/// group that samples it.
pub(super) fn upload_environment(ctx: &GpuContext, shared: &Pipelines, levels: &[(u32, u32, Vec<half::f16>)]) -> GpuEnvironment {
    let chain: Vec<(u32, u32, &[u8])> = levels.iter().map(|(w, h, data)| (*w, *h, bytemuck::cast_slice(data))).collect();
    let texture = upload_mip_chain(ctx, "environment", ENV_FORMAT, 8, &chain);
    let view = texture.create_view(&Default::default());
    let camera_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("camera"),
        layout: &shared.camera_layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: shared.camera_buffer.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&shared.shadow_view) },
            wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&shared.shadow_sampler) },
            wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&view) },
            wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::Sampler(&shared.env_sampler) },
        ],
    });
    GpuEnvironment { camera_group, levels: levels.len() as u32 }
}

/// The black 1×1 map of frames without an environment.
pub(super) fn no_environment() -> Vec<(u32, u32, Vec<half::f16>)> {
    let black = half::f16::from_f32(0.0);
    vec![(1, 1, vec![black, black, black, half::f16::ONE])]
}

/// A texture's levels, full size first: (width, height, RGBA8).
type MipChain = Vec<(u32, u32, Vec<u8>)>;

/// The full mip chain of a texture's pixels, built on the CPU (2×2 box filter, in linear
/// light for sRGB), at the sizes `Texture::mip_sizes` gives.
fn mip_chain(texture: &Texture, rgba: Vec<u8>) -> MipChain {
    let mut chain = vec![(texture.width, texture.height, rgba)];
    for _ in texture.mip_sizes().skip(1) {
        let (w, h, data) = chain.last().expect("one level");
        chain.push(downsample(*w, *h, data, texture.srgb));
    }
    chain
}

/// Uploads a texture with its mip chain.
fn upload_texture(ctx: &GpuContext, tex: &Texture, chain: &[(u32, u32, Vec<u8>)]) -> wgpu::TextureView {
    let format = if tex.srgb { wgpu::TextureFormat::Rgba8UnormSrgb } else { wgpu::TextureFormat::Rgba8Unorm };
    let chain: Vec<(u32, u32, &[u8])> = chain.iter().map(|(w, h, data)| (*w, *h, data.as_slice())).collect();
    upload_mip_chain(ctx, &tex.name, format, 4, &chain).create_view(&Default::default())
}

/// A sampled 2D texture of `format` (`texel_bytes` a texel) with every level of `chain`
/// (width, height, texels; full size first) written.
fn upload_mip_chain(
    ctx: &GpuContext,
    label: &str,
    format: wgpu::TextureFormat,
    texel_bytes: u32,
    chain: &[(u32, u32, &[u8])],
) -> wgpu::Texture {
    let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width: chain[0].0, height: chain[0].1, depth_or_array_layers: 1 },
        mip_level_count: chain.len() as u32,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (mip, &(w, h, data)) in chain.iter().enumerate() {
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: mip as u32,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(texel_bytes * w), rows_per_image: Some(h) },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
    }
    texture
}

/// The next mip level: a 2×2 box filter, averaged in linear light for sRGB colour channels
/// (an odd last row or column is repeated). Rows side by side.
fn downsample(w: u32, h: u32, data: &[u8], srgb: bool) -> (u32, u32, Vec<u8>) {
    use rayon::prelude::*;
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    let (w, h, nw) = (w as usize, h as usize, nw as usize);
    let mut out = vec![0u8; nw * nh as usize * 4];
    let lut = crate::color::lut_to_linear();
    out.par_chunks_mut(nw * 4).enumerate().for_each(|(y, row)| {
        let rows = [(2 * y).min(h - 1) * w, (2 * y + 1).min(h - 1) * w];
        let to_linear = |v: u8| lut[v as usize];
        for (x, px) in row.chunks_exact_mut(4).enumerate() {
            let cols = [(2 * x).min(w - 1), (2 * x + 1).min(w - 1)];
            let (a, b, c, d) = ((rows[0] + cols[0]) * 4, (rows[0] + cols[1]) * 4, (rows[1] + cols[0]) * 4, (rows[1] + cols[1]) * 4);
            for ch in 0..4 {
                let (sa, sb, sc, sd) = (data[a + ch], data[b + ch], data[c + ch], data[d + ch]);
                px[ch] = if srgb && ch < 3 {
                    // Summed in this order, as the chain has always been built (bytes kept).
                    let lin = (to_linear(sa) + to_linear(sb) + to_linear(sc) + to_linear(sd)) / 4.0;
                    crate::color::linear_to_srgb_exact(lin)
                } else {
                    ((sa as u32 + sb as u32 + sc as u32 + sd as u32 + 2) / 4) as u8
                };
            }
        }
    });
    (nw as u32, nh, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mips_average_in_linear_light() {
        // Black and white sRGB average to mid-grey in linear light (188 in sRGB), not 128.
        let data = [0u8, 0, 0, 255, 255, 255, 255, 255];
        let (w, h, out) = downsample(2, 1, &data, true);
        assert_eq!((w, h), (1, 1));
        assert_eq!(out[0], crate::color::linear_to_srgb(0.5));
        assert_eq!(out[3], 255, "alpha averages linearly");
        let (_, _, plain) = downsample(2, 1, &data, false);
        assert_eq!(plain[0], 128);
    }
}
