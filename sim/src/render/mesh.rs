//! What the camera draws: the shell as a height grid over the view, and the drill (burr,
//! neck, shank, handpiece) in its tip frame.

use nalgebra::Vector3;
use trepan_core::camera::CameraModel;

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct Vertex {
    pub(super) pos: [f32; 3],
    pub(super) normal: [f32; 3],
    /// 0 shell, 1 burr, 2 the rest of the drill.
    pub(super) material: f32,
}

/// Dimensions of the drill as drawn, metres, along the tip frame's −z from the burr centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrillShape {
    /// Burr radius.
    pub burr_radius_m: f64,
    /// Radius and length of the neck behind the burr.
    pub neck: (f64, f64),
    /// Radius and length of the shank.
    pub shank: (f64, f64),
    /// Radius and length of the handpiece.
    pub handpiece: (f64, f64),
}

impl DrillShape {
    /// The drill of `assets/cvr038.urdf`: 0.5 mm burr on a thin neck, 1.2 mm shank, 21 mm
    /// handpiece; 115 mm from the burr centre to the flange.
    pub fn cvr038(burr_radius_m: f64) -> Self {
        Self {
            burr_radius_m,
            neck: (0.1e-3, 3e-3),
            shank: (0.6e-3, 17e-3),
            handpiece: (10.5e-3, 95e-3),
        }
    }
}

/// The square of the drilling plane the camera sees, with a 10 % margin: its centre (under the
/// camera) and half side, metres.
pub(super) fn view_square(camera: &CameraModel) -> (Vector3<f64>, f64) {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let view_half = 0.5 * w.max(h) as f64 / camera.intrinsics.fx.min(camera.intrinsics.fy)
        * camera.pose.translation.vector.z.abs()
        * 1.1;
    (camera.pose.translation.vector, view_half)
}

/// The suture map over the camera's view square: `side²` texels, 1 where `suture(x, y)` holds
/// at the texel's centre, rows along +y; with the square's origin and texel size, metres.
/// Texels of 10 µm (at most 1024 a side) draw a 60 µm suture 6 texels wide.
pub(super) fn suture_map(
    camera: &CameraModel,
    suture: &dyn Fn(f64, f64) -> bool,
) -> (Vec<f32>, [f64; 2], f64, u32) {
    let (centre, half) = view_square(camera);
    let side = ((2.0 * half / 10e-6).ceil() as u32).clamp(1, 1024);
    let texel = 2.0 * half / side as f64;
    let origin = [centre.x - half, centre.y - half];
    let mut map = Vec::with_capacity((side * side) as usize);
    for j in 0..side {
        let y = origin[1] + (j as f64 + 0.5) * texel;
        for i in 0..side {
            let x = origin[0] + (i as f64 + 0.5) * texel;
            map.push(if suture(x, y) { 1.0 } else { 0.0 });
        }
    }
    (map, origin, texel, side)
}

/// Spacing of the shell grid where the surface needs it, metres.
const FINE_CELL_M: f64 = 0.25e-3;
/// A block of the grid spans this many fine cells a side.
const BLOCK: u32 = 4;
/// A block is drawn as two triangles only if they put every fine vertex of it this close to
/// where the fine grid puts it, pixels: a small fraction of the 20 µm voxel and of the speckle's
/// 30 µm grain at the camera's scale, so the completion and grain a pixel shows rarely change.
const BLOCK_TOLERANCE_PX: f64 = 0.05;
/// ... and tilt no normal by more than this, radians (Lambert shading then moves by at most
/// 0.65 × this: under one grey level of 255).
const BLOCK_TOLERANCE_RAD: f64 = 2e-3;

/// The shell over what `camera` sees of the drilling plane, at the heights and normals of
/// `surface(x, y) -> (z, normal)` (5 cm below the plane where the specimen is not): vertices and
/// triangles.
///
/// The grid's vertices are 0.25 mm apart, and it is drawn in blocks of 4 × 4 cells: a block
/// whose two triangles reproduce the fine grid within [`BLOCK_TOLERANCE_PX`] and
/// [`BLOCK_TOLERANCE_RAD`] at each of its vertices, none of them off the specimen, is drawn as
/// those two, the others cell by cell. A software rasteriser pays per triangle, and most of an
/// egg's view is smooth shell; the outline, steep and bumpy parts (a skull's) keep every cell.
/// Where a fine block borders a coarse one, the vertices inside their shared edge are put on the
/// coarse edge, so that no crack opens between them.
pub(super) fn shell_grid(
    camera: &CameraModel,
    surface: impl Fn(f64, f64) -> Option<(f64, Vector3<f64>)>,
) -> (Vec<Vertex>, Vec<u32>) {
    let (centre, view_half) = view_square(camera);
    let cells = ((2.0 * view_half / FINE_CELL_M).ceil() as u32).clamp(8, 400);
    let side = cells + 1;
    let at = |i: u32, j: u32| (j * side + i) as usize;
    let mut points = Vec::with_capacity((side * side) as usize);
    let mut off = Vec::with_capacity((side * side) as usize);
    for j in 0..=cells {
        for i in 0..=cells {
            let x = centre.x - view_half + 2.0 * view_half * f64::from(i) / f64::from(cells);
            let y = centre.y - view_half + 2.0 * view_half * f64::from(j) / f64::from(cells);
            let hit = surface(x, y);
            off.push(hit.is_none());
            let (z, n) = hit.unwrap_or((-0.05, Vector3::z()));
            points.push((Vector3::new(x, y, z), n));
        }
    }
    // Blocks per side; the last is partial when `cells` is no multiple of BLOCK, and never coarse.
    let blocks = cells.div_ceil(BLOCK);
    let coarse: Vec<bool> = (0..blocks * blocks)
        .map(|k| {
            let (i0, j0) = ((k % blocks) * BLOCK, (k / blocks) * BLOCK);
            i0 + BLOCK <= cells
                && j0 + BLOCK <= cells
                && block_fits(camera, &points, &off, side, i0, j0)
        })
        .collect();
    let is_coarse =
        |bi: u32, bj: u32| bi < blocks && bj < blocks && coarse[(bj * blocks + bi) as usize];
    // Vertices inside a block edge that a coarse block has: onto that edge.
    let mut placed = points.clone();
    for j in 0..=cells {
        for i in 0..=cells {
            let (on_column, on_row) = (i % BLOCK == 0, j % BLOCK == 0);
            let (bi, bj) = (i / BLOCK, j / BLOCK);
            let (a, b, t) = if on_column && !on_row {
                let coarse_beside = is_coarse(bi, bj) || (bi > 0 && is_coarse(bi - 1, bj));
                if !coarse_beside {
                    continue;
                }
                let j0 = bj * BLOCK;
                (at(i, j0), at(i, j0 + BLOCK), j - j0)
            } else if on_row && !on_column {
                let coarse_beside = is_coarse(bi, bj) || (bj > 0 && is_coarse(bi, bj - 1));
                if !coarse_beside {
                    continue;
                }
                let i0 = bi * BLOCK;
                (at(i0, j), at(i0 + BLOCK, j), i - i0)
            } else {
                continue; // a block's corner, or inside a block
            };
            let t = f64::from(t) / f64::from(BLOCK);
            let ((pa, na), (pb, nb)) = (points[a], points[b]);
            let p = points[at(i, j)].0;
            placed[at(i, j)] = (
                Vector3::new(p.x, p.y, pa.z + t * (pb.z - pa.z)),
                na.lerp(&nb, t),
            );
        }
    }
    // Each quad as its corner vertex (i, j) and its side in cells.
    let mut quads = Vec::new();
    for bj in 0..blocks {
        for bi in 0..blocks {
            let (i0, j0) = (bi * BLOCK, bj * BLOCK);
            if coarse[(bj * blocks + bi) as usize] {
                quads.push((i0, j0, BLOCK));
            } else {
                for j in j0..(j0 + BLOCK).min(cells) {
                    for i in i0..(i0 + BLOCK).min(cells) {
                        quads.push((i, j, 1));
                    }
                }
            }
        }
    }
    // Only the vertices a triangle uses, numbered in the order first used.
    let mut index_of = vec![u32::MAX; placed.len()];
    let mut vertices = Vec::new();
    let mut indices = Vec::with_capacity(quads.len() * 6);
    for (i, j, step) in quads {
        let (a, b, c, d) = (
            at(i, j),
            at(i + step, j),
            at(i, j + step),
            at(i + step, j + step),
        );
        for v in [a, b, d, a, d, c] {
            if index_of[v] == u32::MAX {
                index_of[v] = vertices.len() as u32;
                let (p, n) = placed[v];
                vertices.push(Vertex {
                    pos: [p.x as f32, p.y as f32, p.z as f32],
                    normal: [n.x as f32, n.y as f32, n.z as f32],
                    material: 0.0,
                });
            }
            indices.push(index_of[v]);
        }
    }
    (vertices, indices)
}

/// Whether the block with corner vertex (i0, j0) may be drawn as two triangles (a, b, d) and
/// (a, d, c): every vertex of it, borders included, on the specimen and, interpolated over
/// those triangles, within the tolerances of where the fine grid puts it.
fn block_fits(
    camera: &CameraModel,
    points: &[(Vector3<f64>, Vector3<f64>)],
    off: &[bool],
    side: u32,
    i0: u32,
    j0: u32,
) -> bool {
    let at = |i: u32, j: u32| (j * side + i) as usize;
    let [a, b, c, d] = [
        points[at(i0, j0)],
        points[at(i0 + BLOCK, j0)],
        points[at(i0, j0 + BLOCK)],
        points[at(i0 + BLOCK, j0 + BLOCK)],
    ];
    for j in j0..=j0 + BLOCK {
        for i in i0..=i0 + BLOCK {
            if off[at(i, j)] {
                return false;
            }
            let u = f64::from(i - i0) / f64::from(BLOCK);
            let v = f64::from(j - j0) / f64::from(BLOCK);
            // Barycentric weights over (a, b, d) on and below the diagonal, (a, d, c) above it.
            let (wa, wb, wc, wd) = if u >= v {
                (1.0 - u, u - v, 0.0, v)
            } else {
                (1.0 - v, 0.0, v - u, u)
            };
            let z = wa * a.0.z + wb * b.0.z + wc * c.0.z + wd * d.0.z;
            let n = a.1 * wa + b.1 * wb + c.1 * wc + d.1 * wd;
            let (p, true_n) = points[at(i, j)];
            let moved_px = match (
                camera.project(&p),
                camera.project(&Vector3::new(p.x, p.y, z)),
            ) {
                (Some(q), Some(r)) => (q[0] - r[0]).hypot(q[1] - r[1]),
                _ => f64::INFINITY,
            };
            if moved_px > BLOCK_TOLERANCE_PX || n.angle(&true_n) > BLOCK_TOLERANCE_RAD {
                return false;
            }
        }
    }
    true
}

/// The drill in its tip frame: burr (sphere at the origin, part 1), then along −z the neck,
/// shank and handpiece (cylinders, part 2).
pub(super) fn drill_mesh(d: &DrillShape) -> (Vec<Vertex>, Vec<u32>) {
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let (rings, segments) = (10u32, 16u32);
    for i in 0..=rings {
        let theta = std::f64::consts::PI * i as f64 / rings as f64;
        for j in 0..segments {
            let phi = std::f64::consts::TAU * j as f64 / segments as f64;
            let n = Vector3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            let p = n * d.burr_radius_m;
            vertices.push(Vertex {
                pos: [p.x as f32, p.y as f32, p.z as f32],
                normal: [n.x as f32, n.y as f32, n.z as f32],
                material: 1.0,
            });
        }
    }
    for i in 0..rings {
        for j in 0..segments {
            let a = i * segments + j;
            let b = i * segments + (j + 1) % segments;
            indices.extend_from_slice(&[a, b, a + segments, b, b + segments, a + segments]);
        }
    }
    let mut z = 0.0;
    for (radius, length) in [d.neck, d.shank, d.handpiece] {
        let base = vertices.len() as u32;
        for end in [z, z - length] {
            for j in 0..segments {
                let phi = std::f64::consts::TAU * j as f64 / segments as f64;
                let n = Vector3::new(phi.cos(), phi.sin(), 0.0);
                vertices.push(Vertex {
                    pos: [(radius * n.x) as f32, (radius * n.y) as f32, end as f32],
                    normal: [n.x as f32, n.y as f32, 0.0],
                    material: 2.0,
                });
            }
        }
        for j in 0..segments {
            let (a, b) = (base + j, base + (j + 1) % segments);
            indices.extend_from_slice(&[a, b, a + segments, b, b + segments, a + segments]);
        }
        z -= length;
    }
    (vertices, indices)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper scenario's camera: 150 mm above, 24 mm across 300 pixels.
    fn camera() -> CameraModel {
        CameraModel::looking_down(Vector3::zeros(), 0.15, 0.024, 300, 300)
    }

    /// A sphere of `radius` with its top at the drilling frame's origin.
    fn sphere(radius: f64) -> impl Fn(f64, f64) -> Option<(f64, Vector3<f64>)> {
        move |x, y| {
            let h2 = radius * radius - x * x - y * y;
            (h2 > 0.0).then(|| {
                let z = h2.sqrt() - radius;
                (z, Vector3::new(x, y, z + radius) / radius)
            })
        }
    }

    fn triangles(indices: &[u32]) -> impl Iterator<Item = [usize; 3]> + '_ {
        indices
            .chunks_exact(3)
            .map(|t| [t[0] as usize, t[1] as usize, t[2] as usize])
    }

    fn xy_area(v: &[Vertex], [a, b, c]: [usize; 3]) -> f64 {
        let p = |k: usize| (f64::from(v[k].pos[0]), f64::from(v[k].pos[1]));
        let ((ax, ay), (bx, by), (cx, cy)) = (p(a), p(b), p(c));
        0.5 * ((bx - ax) * (cy - ay) - (cx - ax) * (by - ay)).abs()
    }

    #[test]
    fn a_plane_is_drawn_in_blocks_and_covers_the_view() {
        let camera = camera();
        let (vertices, indices) = shell_grid(&camera, |_, _| Some((0.0, Vector3::z())));
        let (_, half) = view_square(&camera);
        let cells = ((2.0 * half / FINE_CELL_M).ceil() as u32).clamp(8, 400);
        let full = cells / BLOCK;
        let partial_cells = cells * cells - (full * BLOCK) * (full * BLOCK);
        assert_eq!(
            indices.len() as u32 / 3,
            2 * full * full + 2 * partial_cells,
            "{cells} cells a side"
        );
        let area: f64 = triangles(&indices).map(|t| xy_area(&vertices, t)).sum();
        let expected = (2.0 * half) * (2.0 * half);
        assert!((area / expected - 1.0).abs() < 1e-5, "{area} of {expected}");
    }

    #[test]
    fn the_outline_and_strong_curvature_keep_the_fine_cells() {
        let camera = camera();
        // A 40 mm egg-like sphere fills the view: mostly blocks. A 6 mm one ends inside it.
        let (_, big) = shell_grid(&camera, sphere(0.02));
        let (small_vertices, small) = shell_grid(&camera, sphere(0.006));
        let (_, fine) = shell_grid(&camera, |x, y| {
            (x * x + y * y < 0.006 * 0.006).then_some((0.0, Vector3::z()))
        });
        assert!(
            big.len() < fine.len() / 4,
            "{} of {}",
            big.len(),
            fine.len()
        );
        // Every triangle reaching off the small sphere is a fine cell's.
        for t in triangles(&small) {
            let off = t.iter().any(|&k| small_vertices[k].pos[2] < -0.04);
            let side = t
                .iter()
                .flat_map(|&a| t.iter().map(move |&b| (a, b)))
                .map(|(a, b)| (small_vertices[a].pos[0] - small_vertices[b].pos[0]).abs() as f64)
                .fold(0.0, f64::max);
            if off {
                assert!(
                    side < 1.5 * FINE_CELL_M,
                    "a block of {side} m reaches off the specimen"
                );
            }
        }
    }

    #[test]
    fn blocks_put_the_surface_within_the_tolerance_and_leave_no_crack() {
        let camera = camera();
        let surface = sphere(0.012);
        let (vertices, indices) = shell_grid(&camera, &surface);
        let mut blocks = 0;
        for t in triangles(&indices) {
            let p = t.map(|k| Vector3::from(vertices[k].pos.map(f64::from)));
            let (lo, hi) = p
                .iter()
                .fold((p[0], p[0]), |(lo, hi), q| (lo.inf(q), hi.sup(q)));
            if hi.x - lo.x < 2.0 * FINE_CELL_M {
                continue;
            }
            blocks += 1;
            // Within the block's triangle: every fine grid point's projection within tolerance,
            // and every mesh vertex on an edge of it exactly on that edge (no crack).
            let e1 = p[1] - p[0];
            let e2 = p[2] - p[0];
            let det = e1.x * e2.y - e2.x * e1.y;
            let step = (hi.x - lo.x) / f64::from(BLOCK);
            for j in 0..=BLOCK {
                for i in 0..=BLOCK {
                    let (x, y) = (lo.x + f64::from(i) * step, lo.y + f64::from(j) * step);
                    let (dx, dy) = (x - p[0].x, y - p[0].y);
                    let s = (dx * e2.y - e2.x * dy) / det;
                    let r = (e1.x * dy - dx * e1.y) / det;
                    if s < -1e-9 || r < -1e-9 || s + r > 1.0 + 1e-9 {
                        continue;
                    }
                    let z = p[0].z + s * e1.z + r * e2.z;
                    let (truth, _) = surface(x, y).unwrap();
                    let a = camera.project(&Vector3::new(x, y, truth)).unwrap();
                    let b = camera.project(&Vector3::new(x, y, z)).unwrap();
                    let moved = (a[0] - b[0]).hypot(a[1] - b[1]);
                    assert!(
                        moved <= BLOCK_TOLERANCE_PX * 1.01,
                        "{moved} px at ({x}, {y})"
                    );
                }
            }
            for v in &vertices {
                let q = Vector3::from(v.pos.map(f64::from));
                for (a, b) in [(p[0], p[1]), (p[1], p[2]), (p[2], p[0])] {
                    let axis_aligned = (a.x - b.x).abs() < 1e-9 || (a.y - b.y).abs() < 1e-9;
                    let along = (q.xy() - a.xy()).norm() + (q.xy() - b.xy()).norm();
                    let inside = along < (a.xy() - b.xy()).norm() + 1e-9
                        && (q.xy() - a.xy()).norm() > 1e-7
                        && (q.xy() - b.xy()).norm() > 1e-7;
                    if axis_aligned && inside {
                        let t = (q.xy() - a.xy()).norm() / (b.xy() - a.xy()).norm();
                        let z = a.z + t * (b.z - a.z);
                        assert!(
                            (q.z - z).abs() < 1e-8,
                            "a vertex {} m off a block's edge",
                            q.z - z
                        );
                    }
                }
            }
        }
        assert!(blocks > 0, "a 24 mm sphere's top is drawn in blocks");
    }
}
