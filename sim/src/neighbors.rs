//! Neighbour search: oblique cell lists feeding Verlet lists with a skin.
//!
//! The lists hold pairs only (no image shifts): minimum images are taken
//! afresh at every force evaluation, so neither the changing tilt nor the
//! flip invalidates them. They are rebuilt when the particles may have moved
//! by more than the skin relative to each other: twice the largest
//! non-affine displacement since the build, plus the affine change of any
//! pair separation within range, `|d strain| * (r_list + 2 d_max)`.
//!
//! Each particle's neighbours are sorted by index, so the order in which
//! forces are summed does not depend on when the list was built: a run's
//! trajectory is the same however often it rebuilds (resume relies on this).

use crate::lees_edwards::Cell;

#[derive(Clone, Debug, Default)]
pub struct Neighbors {
    pub skin: f64,
    /// CSR: the neighbours of i are `list[offsets[i]..offsets[i + 1]]`.
    pub offsets: Vec<u32>,
    pub list: Vec<u32>,
    ref_ux: Vec<f64>,
    ref_uy: Vec<f64>,
    ref_strain: f64,
    r_list: f64,
    pub builds: u64,
}

impl Neighbors {
    pub fn new(skin: f64) -> Self {
        Self {
            skin,
            ..Default::default()
        }
    }

    #[inline(always)]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.list[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// True when some pair may have come closer than its contact distance
    /// without being in the list.
    pub fn needs_rebuild(&self, cell: &Cell, ux: &[f64], uy: &[f64]) -> bool {
        if self.offsets.len() != ux.len() + 1 {
            return true;
        }
        let mut d2max: f64 = 0.0;
        for i in 0..ux.len() {
            let dx = ux[i] - self.ref_ux[i];
            let dy = uy[i] - self.ref_uy[i];
            d2max = d2max.max(dx * dx + dy * dy);
        }
        let dmax = d2max.sqrt();
        let affine = (cell.strain - self.ref_strain).abs() * (self.r_list + 2.0 * dmax);
        2.0 * dmax + affine >= self.skin
    }

    /// The largest non-affine displacement since the last build.
    pub fn build(
        &mut self,
        cell: &Cell,
        x: &[f64],
        y: &[f64],
        radius: &[f64],
        ux: &[f64],
        uy: &[f64],
    ) {
        let n = x.len();
        let rmax = radius.iter().copied().fold(0.0, f64::max);
        let r_list = 2.0 * rmax + self.skin;
        self.r_list = r_list;
        self.ref_ux.clear();
        self.ref_ux.extend_from_slice(ux);
        self.ref_uy.clear();
        self.ref_uy.extend_from_slice(uy);
        self.ref_strain = cell.strain;
        self.offsets.clear();
        self.list.clear();
        self.builds += 1;

        // Widths of the oblique cell across its two families of edges.
        let d2_len = (cell.tilt * cell.tilt + cell.ly * cell.ly).sqrt();
        let nb1 = (cell.lx * cell.ly / d2_len / r_list).floor() as usize;
        let nb2 = (cell.ly / r_list).floor() as usize;
        let within = |i: usize, j: usize| {
            let (dx, dy, _) = cell.minimum_image(x[j] - x[i], y[j] - y[i]);
            let s = radius[i] + radius[j] + self.skin;
            dx * dx + dy * dy < s * s
        };
        self.offsets.push(0);
        if nb1 < 3 || nb2 < 3 {
            // Too small for cell lists (every bin would be its own neighbour).
            for i in 0..n {
                self.list
                    .extend((0..n).filter(|&j| j != i && within(i, j)).map(|j| j as u32));
                self.offsets.push(self.list.len() as u32);
            }
            return;
        }
        let bin_of = |i: usize| {
            let (s1, s2) = cell.fractional(x[i], y[i]);
            let b1 = ((s1 * nb1 as f64) as usize).min(nb1 - 1);
            let b2 = ((s2 * nb2 as f64) as usize).min(nb2 - 1);
            (b1, b2)
        };
        // Counting sort of the particles by bin.
        let nbins = nb1 * nb2;
        let mut start = vec![0u32; nbins + 1];
        let bins: Vec<(usize, usize)> = (0..n).map(bin_of).collect();
        for &(b1, b2) in &bins {
            start[b1 + nb1 * b2 + 1] += 1;
        }
        for b in 0..nbins {
            start[b + 1] += start[b];
        }
        let mut fill = start.clone();
        let mut sorted = vec![0u32; n];
        for (i, &(b1, b2)) in bins.iter().enumerate() {
            let b = b1 + nb1 * b2;
            sorted[fill[b] as usize] = i as u32;
            fill[b] += 1;
        }
        let mut mine = Vec::new();
        for (i, &(b1, b2)) in bins.iter().enumerate() {
            mine.clear();
            for db2 in [nb2 - 1, 0, 1] {
                let c2 = (b2 + db2) % nb2;
                for db1 in [nb1 - 1, 0, 1] {
                    let c1 = (b1 + db1) % nb1;
                    let b = c1 + nb1 * c2;
                    for &j in &sorted[start[b] as usize..start[b + 1] as usize] {
                        if j as usize != i && within(i, j as usize) {
                            mine.push(j);
                        }
                    }
                }
            }
            mine.sort_unstable();
            self.list.extend_from_slice(&mine);
            self.offsets.push(self.list.len() as u32);
        }
    }
}
