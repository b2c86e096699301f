//! Neighbour search: oblique cell lists feeding Verlet lists with a skin.
//!
//! The lists hold pairs only (no image shifts): minimum images are taken
//! afresh at every force evaluation, so neither the changing tilt nor the
//! flip invalidates them. They are rebuilt when the particles may have moved
//! by more than the skin relative to each other: twice the largest
//! non-affine displacement since the build, plus the affine change of any
//! pair separation within range, `|d strain| * (r_list + 2 d_max)`.
//!
//! The list is a half list: each pair once, stored with its lower index i
//! and sorted by the higher index j, plus the transposed index (for each j,
//! the entries where it is the higher member). Forces are summed through
//! these two in index order, so the order of summation depends neither on
//! the thread count nor on when the list was built: a run's trajectory is
//! the same however often it rebuilds (resume relies on this).

use crate::lees_edwards::Cell;

#[derive(Clone, Debug, Default)]
pub struct Neighbors {
    pub skin: f64,
    /// CSR: the neighbours j > i of i are `list[offsets[i]..offsets[i + 1]]`.
    pub offsets: Vec<u32>,
    pub list: Vec<u32>,
    /// Contact distance `R_i + R_j` of each entry.
    pub reach: Vec<f64>,
    /// Transposed CSR: the entries (indices into `list`) whose higher member
    /// is j are `lower[lower_offsets[j]..lower_offsets[j + 1]]`, by rising i.
    pub lower_offsets: Vec<u32>,
    pub lower: Vec<u32>,
    /// The lower member i of each entry.
    pub owner: Vec<u32>,
    /// Whether `lower` and `lower_offsets` belong to this list (see
    /// [`Neighbors::transpose`]).
    transposed: bool,
    /// Entries whose higher member j lies in a later block of
    /// [`crate::blocks::BLOCK`] particles than i ("cross" entries): the
    /// one-pass force loop cannot add their force to j inside i's block.
    /// They are numbered row by row; those of block b are the slots
    /// `cross_start[b]..cross_start[b + 1]`.
    pub cross_start: Vec<u32>,
    /// Where the one-pass loop adds the force on j of each entry, within its
    /// block's scratch ([`Neighbors::scratch`]): `j - first` for a j in the
    /// block (its first particle `first`), `BLOCK + local slot` for a cross
    /// entry.
    pub target: Vec<u32>,
    /// Transposed: `(j, place)` for every cross entry, by rising j and then
    /// rising i, with the slot's place in the blocks' scratch; those with j
    /// in block b are
    /// `cross_into[cross_into_start[b]..cross_into_start[b + 1]]`.
    pub cross_into: Vec<(u32, u32)>,
    pub cross_into_start: Vec<u32>,
    ref_ux: Vec<f64>,
    ref_uy: Vec<f64>,
    /// The largest squared displacement since the build, where the last
    /// move measured it for the current u (see [`Neighbors::note_moved`]).
    moved2: Option<f64>,
    ref_strain: f64,
    r_list: f64,
    pub builds: u64,
    /// Set by [`Neighbors::invalidate`]: rebuild at the next evaluation.
    stale: bool,
}

impl Neighbors {
    pub fn new(skin: f64) -> Self {
        Self {
            skin,
            ..Default::default()
        }
    }

    /// The entries of the pairs (i, j > i).
    #[inline(always)]
    pub fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i] as usize..self.offsets[i + 1] as usize
    }

    /// The entries of the pairs (j < i, i), by rising j.
    #[inline(always)]
    pub fn lower_of(&self, i: usize) -> &[u32] {
        debug_assert!(self.transposed, "Neighbors::transpose first");
        &self.lower[self.lower_offsets[i] as usize..self.lower_offsets[i + 1] as usize]
    }

    /// The places of block b's scratch in the one-pass loop's buffer: one
    /// per particle of a full block, then one per cross slot.
    #[inline(always)]
    pub fn scratch(&self, b: usize) -> std::ops::Range<usize> {
        use crate::blocks::BLOCK;
        b * BLOCK + self.cross_start[b] as usize..(b + 1) * BLOCK + self.cross_start[b + 1] as usize
    }

    /// `(j, place)` of the cross entries whose higher member is in block b.
    #[inline(always)]
    pub fn cross_into_block(&self, b: usize) -> &[(u32, u32)] {
        &self.cross_into[self.cross_into_start[b] as usize..self.cross_into_start[b + 1] as usize]
    }

    /// The non-affine displacements at the last build, for a move of `n`
    /// particles that measures the displacement since then as it goes. A
    /// move follows a force evaluation, which builds the list first.
    pub fn reference(&self, n: usize) -> (&[f64], &[f64]) {
        assert_eq!(
            self.ref_ux.len(),
            n,
            "a move before the first force evaluation"
        );
        (&self.ref_ux, &self.ref_uy)
    }

    /// The move that just set u found `moved2` as the largest squared
    /// displacement since the build; the next [`Neighbors::needs_rebuild`]
    /// uses it instead of a pass over the particles. Whatever changes u
    /// other than that move must not call this.
    pub fn note_moved(&mut self, moved2: f64) {
        self.moved2 = Some(moved2);
    }

    /// True when some pair may have come closer than its contact distance
    /// without being in the list.
    pub fn needs_rebuild(&mut self, cell: &Cell, ux: &[f64], uy: &[f64]) -> bool {
        if self.stale || self.offsets.len() != ux.len() + 1 {
            return true;
        }
        let d2max = match self.moved2.take() {
            Some(d2) => d2,
            None => self.largest_moved2(ux, uy),
        };
        let dmax = d2max.sqrt();
        let affine = (cell.strain - self.ref_strain).abs() * (self.r_list + 2.0 * dmax);
        2.0 * dmax + affine >= self.skin
    }

    fn largest_moved2(&self, ux: &[f64], uy: &[f64]) -> f64 {
        let (rx, ry) = (&self.ref_ux[..ux.len()], &self.ref_uy[..ux.len()]);
        let mut d2max: f64 = 0.0;
        for i in 0..ux.len() {
            let dx = ux[i] - rx[i];
            let dy = uy[i] - ry[i];
            let d2 = dx * dx + dy * dy;
            // NaN never rebuilds here; the run loop stops on it.
            d2max = if d2 > d2max { d2 } else { d2max };
        }
        d2max
    }

    /// Rebuilds the list for the current positions (the search on `team`
    /// where there is one).
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        &mut self,
        cell: &Cell,
        x: &[f64],
        y: &[f64],
        radius: &[f64],
        ux: &[f64],
        uy: &[f64],
        team: Option<&crate::team::Team>,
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
        self.moved2 = None;
        self.stale = false;
        self.offsets.clear();
        self.list.clear();
        self.builds += 1;
        self.build_half(cell, x, y, radius, r_list, team);
        // Contact distances, owners and the transposed index.
        self.reach.clear();
        self.owner.clear();
        for i in 0..n {
            for e in self.range(i) {
                self.reach.push(radius[i] + radius[self.list[e] as usize]);
                self.owner.push(i as u32);
            }
        }
        self.transposed = false;
        self.index_cross_entries(n);
    }

    /// Has the next force evaluation rebuild the list, wherever the
    /// particles are (a pair-drag factor is made on the list: see
    /// [`crate::contact_laplacian`]). Forces do not depend on when the list
    /// was built, so this changes no trajectory by itself.
    pub fn invalidate(&mut self) {
        self.stale = true;
    }

    /// Builds the transposed index (`lower`, `lower_offsets`) of this list
    /// if it is not built yet: only the pair pass that records the contact
    /// geometry (pair drag) reads it, so mean drag never pays for it.
    pub fn transpose(&mut self) {
        if self.transposed {
            return;
        }
        let n = self.offsets.len().saturating_sub(1);
        self.lower_offsets.clear();
        self.lower_offsets.resize(n + 1, 0);
        for &j in &self.list {
            self.lower_offsets[j as usize + 1] += 1;
        }
        for j in 0..n {
            self.lower_offsets[j + 1] += self.lower_offsets[j];
        }
        let mut fill = self.lower_offsets.clone();
        self.lower.clear();
        self.lower.resize(self.list.len(), 0);
        // Entries are visited by rising owner, so each j's list rises in i.
        for (e, &j) in self.list.iter().enumerate() {
            self.lower[fill[j as usize] as usize] = e as u32;
            fill[j as usize] += 1;
        }
        self.transposed = true;
    }

    fn index_cross_entries(&mut self, n: usize) {
        use crate::blocks::BLOCK;
        self.cross_start.clear();
        self.target.clear();
        self.target.resize(self.list.len(), 0);
        self.cross_into.clear();
        let mut slots = 0u32;
        for i in 0..n {
            let b = i / BLOCK;
            if i % BLOCK == 0 {
                self.cross_start.push(slots);
            }
            let (first, block_end) = (b * BLOCK, (b + 1) * BLOCK);
            let local0 = self.cross_start[b];
            for e in self.range(i) {
                let j = self.list[e];
                if j as usize >= block_end {
                    self.target[e] = (BLOCK as u32) + slots - local0;
                    let place = (block_end as u32) + slots;
                    self.cross_into.push((j, place));
                    slots += 1;
                } else {
                    self.target[e] = j - first as u32;
                }
            }
        }
        self.cross_start.push(slots);
        // Places rise with i, so this orders by j and then by rising i.
        self.cross_into.sort_unstable();
        self.cross_into_start.clear();
        for b in 0..=n.div_ceil(BLOCK) {
            let first = (b * BLOCK) as u32;
            let at = self.cross_into.partition_point(|&(j, _)| j < first);
            self.cross_into_start.push(at as u32);
        }
    }

    fn build_half(
        &mut self,
        cell: &Cell,
        x: &[f64],
        y: &[f64],
        radius: &[f64],
        r_list: f64,
        team: Option<&crate::team::Team>,
    ) {
        let n = x.len();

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
                    .extend((i + 1..n).filter(|&j| within(i, j)).map(|j| j as u32));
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
        // The rows of particles `range`: their list entries and row ends.
        let rows = |range: std::ops::Range<usize>| {
            let mut list = Vec::with_capacity(4 * range.len());
            let mut ends = Vec::with_capacity(range.len());
            for i in range {
                let (b1, b2) = bins[i];
                let row = list.len();
                for db2 in [nb2 - 1, 0, 1] {
                    let c2 = (b2 + db2) % nb2;
                    for db1 in [nb1 - 1, 0, 1] {
                        let c1 = (b1 + db1) % nb1;
                        let b = c1 + nb1 * c2;
                        for &j in &sorted[start[b] as usize..start[b + 1] as usize] {
                            if j as usize > i && within(i, j as usize) {
                                list.push(j);
                            }
                        }
                    }
                }
                list[row..].sort_unstable();
                ends.push(list.len() as u32);
            }
            (list, ends)
        };
        const ROWS: usize = 1024;
        let parts: Vec<(Vec<u32>, Vec<u32>)> = match team.filter(|_| n > ROWS) {
            Some(team) => team.run_blocks((0..n.div_ceil(ROWS)).collect(), |_, c| {
                rows(c * ROWS..((c + 1) * ROWS).min(n))
            }),
            None => vec![rows(0..n)],
        };
        for (list, ends) in parts {
            let base = self.list.len() as u32;
            self.offsets.extend(ends.iter().map(|&e| base + e));
            self.list.extend_from_slice(&list);
        }
    }
}
