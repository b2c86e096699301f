//! Particle quantities on the oblique grid (thesis appendix A): an
//! `ng x ng` grid along the current cell's Bravais vectors `d1 = (L, 0)`,
//! `d2 = (tilt, L)`, filled by linear (barycentric) interpolation on a
//! Delaunay triangulation of the particles and of their periodic images in
//! a margin around the cell, so that nodes near the boundary are
//! interpolated from their true neighbours across it.
//!
//! Node `(i, j)` sits at fractional coordinates `s = (i, j) / ng - 1/2`, the
//! corner of the frame's centred cell, and `values[j * ng + i]` holds it (the
//! layout of [`crate::spectra`]). The triangulation and the weights depend
//! only on the positions, so one [`ObliqueGrid`] serves every per-particle
//! quantity of a frame.

use delaunator::{Point, triangulate};
use durian_schema::v1::Field2D;

/// The default grid spacing, in the units of the radii (docs/src/analyzers/field-numerics.md: `Ng = L / 0.5`).
pub const SPACING: f64 = 0.5;

/// A particle or one of its periodic images: `r + n1 d1 + n2 d2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Image {
    pub particle: u32,
    pub n1: i8,
    pub n2: i8,
}

/// The interpolation weights of every node of one frame's grid.
pub struct ObliqueGrid {
    pub ng: usize,
    pub l: f64,
    pub tilt: f64,
    images: Vec<Image>,
    /// Per node: three images (indices into `images`) and their weights.
    nodes: Vec<([u32; 3], [f64; 3])>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GridError {
    #[error(
        "{0} grid nodes lie outside the triangulated particles (too few particles for the margin?)"
    )]
    Uncovered(usize),
    #[error("need at least 3 particles and a grid of 2 x 2 or more (got {particles} and {ng})")]
    TooSmall { particles: usize, ng: usize },
}

impl ObliqueGrid {
    /// The grid of particles at `(x, y)` (frame coordinates, wrapped in the
    /// centred cell of side `l` and `tilt`), with images in a margin of
    /// `margin` (a fraction of the cell) on every side.
    pub fn new(
        x: &[f64],
        y: &[f64],
        l: f64,
        tilt: f64,
        ng: usize,
        margin: f64,
    ) -> Result<Self, GridError> {
        if x.len() < 3 || ng < 2 {
            return Err(GridError::TooSmall {
                particles: x.len(),
                ng,
            });
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { Self::build_avx2(x, y, l, tilt, ng, margin) };
        }
        Self::build(x, y, l, tilt, ng, margin)
    }

    /// [`ObliqueGrid::new`] compiled for AVX2: the same operations in the
    /// same order, so the same grid to the bit, with the roundings (`floor`,
    /// `ceil`) as instructions rather than calls.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn build_avx2(
        x: &[f64],
        y: &[f64],
        l: f64,
        tilt: f64,
        ng: usize,
        margin: f64,
    ) -> Result<Self, GridError> {
        Self::build(x, y, l, tilt, ng, margin)
    }

    #[inline(always)]
    fn build(
        x: &[f64],
        y: &[f64],
        l: f64,
        tilt: f64,
        ng: usize,
        margin: f64,
    ) -> Result<Self, GridError> {
        // Fractional coordinates; the triangulation is done on physical
        // positions, where Delaunay gives well-shaped triangles.
        let mut images = Vec::with_capacity(x.len() * (1.0 + 4.5 * margin) as usize);
        let mut points = Vec::with_capacity(images.capacity());
        let lim = 0.5 + margin;
        for (k, (&xk, &yk)) in x.iter().zip(y).enumerate() {
            let s2 = yk / l;
            let s1 = (xk - s2 * tilt) / l;
            let (s1, s2) = (s1 - s1.round(), s2 - s2.round());
            for n2 in -1i8..=1 {
                for n1 in -1i8..=1 {
                    let (t1, t2) = (s1 + n1 as f64, s2 + n2 as f64);
                    if t1.abs() < lim && t2.abs() < lim {
                        images.push(Image {
                            particle: k as u32,
                            n1,
                            n2,
                        });
                        points.push(Point {
                            x: t1 * l + t2 * tilt,
                            y: t2 * l,
                        });
                    }
                }
            }
        }
        let triangulation = triangulate(&points);
        // Rasterise each triangle over the nodes in its bounding box, in
        // grid coordinates g = (s + 1/2) ng: barycentric weights are affine
        // invariant, so they can be computed there.
        let to_grid = |p: &Point| {
            let s2 = p.y / l;
            let s1 = (p.x - s2 * tilt) / l;
            ((s1 + 0.5) * ng as f64, (s2 + 0.5) * ng as f64)
        };
        // Each point is a corner of about six triangles: converted once.
        let corners: Vec<(f64, f64)> = points.iter().map(to_grid).collect();
        // Zeros come from the allocator; a node left uncovered is an error below.
        let mut nodes = vec![([0u32; 3], [0.0; 3]); ng * ng];
        let mut covered = vec![false; ng * ng];
        for t in triangulation.triangles.chunks_exact(3) {
            let v = [corners[t[0]], corners[t[1]], corners[t[2]]];
            let det = (v[1].0 - v[0].0) * (v[2].1 - v[0].1) - (v[2].0 - v[0].0) * (v[1].1 - v[0].1);
            if det.abs() < 1e-300 {
                continue;
            }
            let (xmin, xmax) = (
                v[0].0.min(v[1].0).min(v[2].0),
                v[0].0.max(v[1].0).max(v[2].0),
            );
            let (ymin, ymax) = (
                v[0].1.min(v[1].1).min(v[2].1),
                v[0].1.max(v[1].1).max(v[2].1),
            );
            let i0 = xmin.ceil().max(0.0) as usize;
            let i1 = (xmax.floor().min(ng as f64 - 1.0)).max(-1.0);
            let j0 = ymin.ceil().max(0.0) as usize;
            let j1 = (ymax.floor().min(ng as f64 - 1.0)).max(-1.0);
            if i1 < 0.0 || j1 < 0.0 {
                continue;
            }
            for j in j0..=j1 as usize {
                for i in i0..=i1 as usize {
                    let node = j * ng + i;
                    if covered[node] {
                        continue;
                    }
                    let (px, py) = (i as f64, j as f64);
                    let w1 = ((px - v[0].0) * (v[2].1 - v[0].1)
                        - (v[2].0 - v[0].0) * (py - v[0].1))
                        / det;
                    let w2 = ((v[1].0 - v[0].0) * (py - v[0].1)
                        - (px - v[0].0) * (v[1].1 - v[0].1))
                        / det;
                    let w0 = 1.0 - w1 - w2;
                    const EDGE: f64 = -1e-12;
                    if w0 >= EDGE && w1 >= EDGE && w2 >= EDGE {
                        nodes[node] = ([t[0] as u32, t[1] as u32, t[2] as u32], [w0, w1, w2]);
                        covered[node] = true;
                    }
                }
            }
        }
        let missing = covered.iter().filter(|c| !**c).count();
        if missing > 0 {
            return Err(GridError::Uncovered(missing));
        }
        Ok(Self {
            ng,
            l,
            tilt,
            images,
            nodes,
        })
    }

    /// The grid of a frame at the default spacing (`ng = round(L / 0.5)`)
    /// with a 10% margin.
    pub fn of_frame(x: &[f64], y: &[f64], l: f64, tilt: f64) -> Result<Self, GridError> {
        Self::new(x, y, l, tilt, nodes_for(l, SPACING), 0.1)
    }

    /// A per-particle quantity (periodic: images carry their particle's value).
    pub fn interpolate(&self, values: &[f64]) -> Vec<f64> {
        self.interpolate_with(|image| values[image.particle as usize])
    }

    /// The quantity an image carries given by `value` (e.g. a non-periodic
    /// field evaluated at the image's position, for tests).
    pub fn interpolate_with(&self, value: impl Fn(Image) -> f64) -> Vec<f64> {
        self.nodes
            .iter()
            .map(|(idx, w)| {
                (0..3)
                    .map(|k| w[k] * value(self.images[idx[k] as usize]))
                    .sum()
            })
            .collect()
    }

    /// Node `(i, j)`'s position.
    pub fn node(&self, i: usize, j: usize) -> (f64, f64) {
        node_position(i, j, self.ng, self.l, self.tilt)
    }

    /// A field on this grid as a result, in the frame's coordinates.
    pub fn field2d(&self, values: Vec<f64>, label: &str) -> Field2D {
        let ng = self.ng as f64;
        let (ox, oy) = self.node(0, 0);
        Field2D {
            nx: self.ng as u32,
            ny: self.ng as u32,
            values,
            basis: "oblique".into(),
            origin_x: ox,
            origin_y: oy,
            e1_x: self.l / ng,
            e1_y: 0.0,
            e2_x: self.tilt / ng,
            e2_y: self.l / ng,
            label: label.into(),
            x_label: "x [D_S]".into(),
            y_label: "y [D_S]".into(),
        }
    }
}

/// The node count per side for a cell of side `l` at `spacing` (at least 4).
pub fn nodes_for(l: f64, spacing: f64) -> usize {
    ((l / spacing).round() as usize).max(4)
}

/// The position of node `(i, j)` of an `ng x ng` grid on the centred cell.
pub fn node_position(i: usize, j: usize, ng: usize, l: f64, tilt: f64) -> (f64, f64) {
    let s1 = i as f64 / ng as f64 - 0.5;
    let s2 = j as f64 / ng as f64 - 0.5;
    (s1 * l + s2 * tilt, s2 * l)
}

/// The physical position of an image of the particle at `(x, y)`.
pub fn image_position(x: f64, y: f64, image: Image, l: f64, tilt: f64) -> (f64, f64) {
    (
        x + image.n1 as f64 * l + image.n2 as f64 * tilt,
        y + image.n2 as f64 * l,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::rng::Rng;

    /// `n` particles at random in the centred cell.
    fn particles(n: usize, l: f64, tilt: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|_| {
                let (s1, s2) = (rng.uniform() - 0.5, rng.uniform() - 0.5);
                (s1 * l + s2 * tilt, s2 * l)
            })
            .unzip()
    }

    #[test]
    fn a_linear_field_is_reproduced_exactly_inside_and_across_the_boundary() {
        let (l, ng) = (12.0, 24);
        for tilt in [0.0, 0.25 * l, -0.5 * l] {
            let (x, y) = particles(600, l, tilt, 7);
            let grid = ObliqueGrid::new(&x, &y, l, tilt, ng, 0.1).unwrap();
            let f = |x: f64, y: f64| 0.3 * x - 1.7 * y + 0.25;
            // Each image carries the field at its own position, so nodes
            // whose triangle reaches across the boundary test the images.
            let values = grid.interpolate_with(|im| {
                let k = im.particle as usize;
                let (xi, yi) = image_position(x[k], y[k], im, l, tilt);
                f(xi, yi)
            });
            let mut across = 0;
            for j in 0..ng {
                for i in 0..ng {
                    let (xn, yn) = grid.node(i, j);
                    let got = values[j * ng + i];
                    assert!(
                        (got - f(xn, yn)).abs() < 1e-10,
                        "tilt {tilt} node ({i},{j}): {got} vs {}",
                        f(xn, yn)
                    );
                    let (idx, _) = grid.nodes[j * ng + i];
                    if idx.iter().any(|&m| {
                        grid.images[m as usize].n1 != 0 || grid.images[m as usize].n2 != 0
                    }) {
                        across += 1;
                    }
                }
            }
            assert!(across >= ng, "tilt {tilt}: only {across} nodes used images");
        }
    }

    #[test]
    fn a_periodic_field_is_continuous_across_the_boundary() {
        // A smooth wave periodic on the sheared cell, sampled at the
        // particles: the error at the boundary is no worse than inside.
        let (l, ng) = (16.0, 32);
        for tilt in [0.0, 0.25 * l, -0.5 * l] {
            let (kx, ky) = crate::spectra::wavevector(1, 1, l, tilt);
            let f = |x: f64, y: f64| (kx * x + ky * y).sin();
            let (x, y) = particles(2000, l, tilt, 3);
            let grid = ObliqueGrid::new(&x, &y, l, tilt, ng, 0.1).unwrap();
            let v: Vec<f64> = x.iter().zip(&y).map(|(&a, &b)| f(a, b)).collect();
            let g = grid.interpolate(&v);
            let (mut edge, mut inner) = (0.0f64, 0.0f64);
            for j in 0..ng {
                for i in 0..ng {
                    let (xn, yn) = grid.node(i, j);
                    let e = (g[j * ng + i] - f(xn, yn)).abs();
                    if i == 0 || j == 0 || i == ng - 1 || j == ng - 1 {
                        edge = edge.max(e);
                    } else {
                        inner = inner.max(e);
                    }
                }
            }
            assert!(
                edge < 0.1 && inner < 0.1 && edge < 2.0 * inner,
                "tilt {tilt}: edge {edge}, inner {inner}"
            );
        }
    }

    #[test]
    fn too_few_particles_are_an_error_not_a_wrong_field() {
        assert!(matches!(
            ObliqueGrid::new(&[0.0, 1.0], &[0.0, 1.0], 4.0, 0.0, 8, 0.1),
            Err(GridError::TooSmall { .. })
        ));
    }
}
