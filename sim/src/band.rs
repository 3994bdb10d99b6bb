//! The voxel band: shell and membrane as cubic voxels in an annulus around the planned circle,
//! with material removal by a spherical burr, the contact force, membrane damage and the ground
//! truth of completion.
//!
//! Layout: vertical columns of voxels on a square grid in the drilling frame (x, y), only the
//! columns whose centres lie in the annulus are stored, so memory grows with the band, not the
//! egg. A column holds up to 64 voxels as a bit set, from its top layer down: first the shell,
//! then the membrane. Layer k spans z ∈ [kΔ, (k+1)Δ) in the drilling frame, in f64, so
//! micrometres survive. A voxel is inside the burr when its centre is.
//!
//! Removal law (Archard/Preston): the shell voxels inside the burr carry the contact; the
//! normal force is `contact_stiffness` times their volume (a penalty that spreads a typical
//! force over hundreds of voxels), along the mean direction from the material to the burr
//! centre, and they are worn away at the volume rate `removal × force × surface speed`, shared
//! among them (so each loses integrity at removal × stiffness × speed per second). The burr's
//! position is the platform's to settle against the force (its compliance, `SimPlatform`).
//!
//! Membrane law: the membrane is not cut. Where the burr comes within `gap` of its top (the
//! burr's run-out and the servo error), it is pressed as an elastic foundation (pressure =
//! modulus × compression / thickness, the compression counted from the gap) and worn at
//! `wear × pressure × surface speed` (Archard), accumulated per column over the whole trial.
//! The membrane is backed by the egg's contents, so wear thins it in place without taking its
//! top out of the burr's reach: a burr held at one depth keeps wearing it.
//!
//! Why not parry's `Voxels`: the drill–shell interaction needs the overlapped voxels of one
//! sphere per substep, their layer (shell or membrane) and a partial integrity per voxel;
//! parry's voxel queries return voxels (no materials, no integrity), its `contact`/`distance`
//! are unsupported for voxels, and rapier contacts against sub-millimetre voxels in a metre
//! world are unreliable (tried on the pinned rapier 0.36 with 0.25 mm voxels in metres: shapes
//! dropped on a voxel plate rest too deep or fall through, depending on where they land; see
//! docs/experiments/README.md). `benches/voxel_removal.rs` measures both.

use nalgebra::Vector3;

use crate::egg::ColumnGeometry;

/// Integrity of an untouched voxel.
const INTACT: u16 = u16::MAX;
/// No integrity slot allocated (the column was never touched).
const NO_SLOT: u32 = u32::MAX;

/// One column of voxels.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Column {
    /// Layer index of the topmost voxel.
    k_top: i32,
    /// Shell voxels, from the top.
    n_shell: u8,
    /// Membrane voxels, below the shell.
    n_membrane: u8,
    /// Bit b set = the voxel of layer k_top − b is present.
    filled: u64,
    /// Exact height of the shell–membrane interface.
    membrane_top_z: f64,
    /// Vertical thickness of the membrane.
    membrane_thickness: f32,
    /// The hard layer is a suture (worn under the suture law).
    suture: bool,
    /// The soft layer lies over what must not be reached (a skull's sinus).
    no_go: bool,
    /// Index into the integrity pool, or `NO_SLOT`.
    slot: u32,
    /// Seconds the burr has been in contact with the membrane here (within the gap).
    rub_s: f32,
    /// Membrane worn away here, metres.
    wear_m: f32,
    /// The deepest the burr's lowest point has been below the membrane's top here, metres
    /// (−∞ until it came within the gap).
    deepest_press_m: f32,
}

impl Column {
    fn layers(&self) -> u32 {
        self.n_shell as u32 + self.n_membrane as u32
    }
}

/// A contiguous run of stored columns in one grid row.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Span {
    i_start: u32,
    i_end: u32,
    first: u32,
}

/// Where the burr pressed or wore the membrane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MembraneContact {
    /// Column centre, drilling frame, metres.
    pub x_m: f64,
    /// Column centre, drilling frame, metres.
    pub y_m: f64,
    /// How far the burr reached below the shell–membrane interface, metres (negative: above
    /// it, within the gap).
    pub penetration_m: f64,
    /// Accumulated contact there, seconds.
    pub rub_s: f64,
    /// Accumulated wear there, metres.
    pub wear_m: f64,
    /// The deepest the burr has pressed there so far, metres (as `penetration_m`).
    pub deepest_press_m: f64,
    /// The membrane's thickness there, metres.
    pub thickness_m: f64,
}

/// What one application of the burr did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BurrContact {
    /// Voxels removed in this step.
    pub removed_voxels: u32,
    /// Volume of shell inside the burr, m³.
    pub interference_m3: f64,
    /// Normal contact force on the burr (shell and membrane), N.
    pub force_n: Vector3<f64>,
    /// An upper bound on how fast the upward force grows as the burr goes down, N/m: the
    /// penalty over the burr's projected area plus the membrane's foundation in reach, for the
    /// platform's compliance solve.
    pub stiffness_n_per_m: f64,
    /// Shell left under the burr's lowest point (the column under its centre), metres.
    pub shell_below_m: f64,
    /// Whether any shell is inside the burr.
    pub touches_shell: bool,
    /// Deepest reach below the membrane's top in this step, metres (0 when none).
    pub max_penetration_m: f64,
    /// The membrane column pressed deepest for its thickness, when the burr touched it.
    pub deepest_membrane: Option<MembraneContact>,
    /// The touched membrane column worn most for its thickness.
    pub most_worn: Option<MembraneContact>,
}

/// Parameters of the band and the burr's material law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandParams {
    /// Edge of a voxel, metres.
    pub voxel_m: f64,
    /// Inner radius of the annulus, metres.
    pub inner_radius_m: f64,
    /// Outer radius, metres.
    pub outer_radius_m: f64,
    /// Archard removal: shell volume removed per newton of normal force per metre the burr's
    /// surface slides, m³/(N·m) = m²/N.
    pub removal_m2_per_n: f64,
    /// The same for the columns whose hard layer is a suture, m²/N.
    pub suture_removal_m2_per_n: f64,
    /// Force per interference volume, N/m³.
    pub contact_stiffness_n_per_m3: f64,
    /// The membrane's contact and wear.
    pub membrane: MembraneLaw,
}

impl BandParams {
    /// Integrity a shell voxel inside the burr loses per second at a surface speed, 1/s.
    pub fn removal_rate_per_s(&self, surface_speed_m_per_s: f64) -> f64 {
        self.removal_m2_per_n * self.contact_stiffness_n_per_m3 * surface_speed_m_per_s
    }

    /// The same for a suture's voxel, 1/s.
    pub fn suture_removal_rate_per_s(&self, surface_speed_m_per_s: f64) -> f64 {
        self.suture_removal_m2_per_n * self.contact_stiffness_n_per_m3 * surface_speed_m_per_s
    }
}

/// How the burr presses and wears the membrane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MembraneLaw {
    /// Young's modulus of the membrane as an elastic foundation, Pa.
    pub modulus_pa: f64,
    /// Archard wear: depth worn per pascal of pressure per metre slid, 1/Pa.
    pub wear_per_pa: f64,
    /// Contact counts from this far above the membrane's top, metres (run-out, servo error).
    pub gap_m: f64,
}

impl MembraneLaw {
    /// The egg membrane's law a scenario's `[sim]` gives, in SI.
    pub fn of(sim: &crate::settings::SimConfig) -> Self {
        Self {
            modulus_pa: sim.membrane_modulus_mpa * 1e6,
            // µm/(MPa·m) → m/(Pa·m).
            wear_per_pa: sim.membrane_wear_um_per_mpa_m * 1e-12,
            gap_m: sim.contact_gap_um * 1e-6,
        }
    }

    /// The dura's law from `[skull]`, touched from `[sim]`'s contact gap (the burr's run-out
    /// and the servo error are the arm's, not the tissue's).
    pub fn dura(sim: &crate::settings::SimConfig, skull: &crate::settings::SkullConfig) -> Self {
        Self {
            modulus_pa: skull.dura_modulus_mpa * 1e6,
            wear_per_pa: skull.dura_wear_um_per_mpa_m * 1e-12,
            gap_m: sim.contact_gap_um * 1e-6,
        }
    }
}

/// Why a band could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BandError {
    /// The surface is missing under part of the band.
    #[error("the egg does not lie under the band at ({x_m:.4}, {y_m:.4}) m")]
    NoSurface {
        /// Where.
        x_m: f64,
        /// Where.
        y_m: f64,
    },
    /// A column needs more than 64 voxels.
    #[error(
        "shell and membrane need {layers} voxels of {voxel_um} µm in one column; at most 64 fit: use larger voxels"
    )]
    TooManyLayers {
        /// Layers needed.
        layers: i64,
        /// Voxel edge.
        voxel_um: f64,
    },
    /// Bad parameters.
    #[error("band: {0}")]
    Params(String),
}

/// The voxelised shell and membrane in an annulus.
#[derive(Debug, Clone)]
pub struct Band {
    params: BandParams,
    /// Columns per grid side; column i has its centre at x = (i − half + 0.5)·Δ.
    half: i64,
    rows: Vec<[Option<Span>; 2]>,
    columns: Vec<Column>,
    centres: Vec<[f64; 2]>,
    integrity: Vec<[u16; 64]>,
    shell_voxels: u64,
    removed_shell: u64,
    removed_membrane: u64,
    /// Scratch: the columns under the burr in the current step.
    touched: Vec<usize>,
    /// Tells this band from others to a renderer's copy of its completion ([`ChangedColumns`]).
    id: u64,
    /// Counts the steps that changed a column's shell.
    generation: u64,
    /// The generation at the last [`take_changed`](Self::take_changed).
    taken_at: u64,
    /// The columns whose shell changed since then, each once, and which those are.
    changed: Vec<u32>,
    listed: Vec<bool>,
}

/// The columns whose completion changed between two generations of a band: what a copy of its
/// completion grid needs to stay current ([`Band::take_changed`]).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ChangedColumns {
    /// The band they belong to.
    pub band: u64,
    /// The generation the copy must show for the change to bring it up to date.
    pub since: u64,
    /// The generation it shows after.
    pub until: u64,
    /// Column indices, each once.
    pub columns: Vec<u32>,
}

/// Tells bands apart: each takes the next.
static NEXT_BAND_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

impl Band {
    /// Voxelises the layers `geometry(x, y)` gives over the annulus.
    pub fn new(
        params: BandParams,
        mut geometry: impl FnMut(f64, f64) -> Option<ColumnGeometry>,
    ) -> Result<Self, BandError> {
        let p = &params;
        let m = &p.membrane;
        if !(p.voxel_m > 0.0
            && p.inner_radius_m >= 0.0
            && p.outer_radius_m > p.inner_radius_m
            && p.removal_m2_per_n >= 0.0
            && p.suture_removal_m2_per_n >= 0.0
            && p.contact_stiffness_n_per_m3 > 0.0
            && m.modulus_pa > 0.0
            && m.wear_per_pa >= 0.0
            && m.gap_m >= 0.0)
        {
            return Err(BandError::Params(format!("{p:?}")));
        }
        let d = p.voxel_m;
        let half = (p.outer_radius_m / d).ceil() as i64;
        let (r_in2, r_out2) = (p.inner_radius_m.powi(2), p.outer_radius_m.powi(2));
        let centre = |i: i64| (i - half) as f64 * d + 0.5 * d;
        let mut rows = Vec::with_capacity(2 * half as usize);
        let mut columns = Vec::new();
        let mut centres = Vec::new();
        let mut shell_voxels = 0;
        for j in 0..2 * half {
            let y = centre(j);
            let mut spans = [None, None];
            let mut open: Option<Span> = None;
            let mut count = 0;
            for i in 0..=2 * half {
                let x = centre(i);
                let r2 = x * x + y * y;
                let inside = i < 2 * half && r2 >= r_in2 && r2 <= r_out2;
                match (inside, open.as_mut()) {
                    (true, None) => {
                        open = Some(Span {
                            i_start: i as u32,
                            i_end: i as u32 + 1,
                            first: columns.len() as u32,
                        })
                    }
                    (true, Some(span)) => span.i_end = i as u32 + 1,
                    (false, Some(_)) => {
                        spans[count] = open.take();
                        count += 1;
                    }
                    (false, None) => {}
                }
                if inside {
                    let g = geometry(x, y).ok_or(BandError::NoSurface { x_m: x, y_m: y })?;
                    let column = voxelise(&g, d)?;
                    shell_voxels += column.n_shell as u64;
                    columns.push(column);
                    centres.push([x, y]);
                }
            }
            rows.push(spans);
        }
        let n_columns = columns.len();
        Ok(Self {
            params,
            half,
            rows,
            columns,
            centres,
            integrity: Vec::new(),
            shell_voxels,
            removed_shell: 0,
            removed_membrane: 0,
            touched: Vec::new(),
            id: NEXT_BAND_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            generation: 0,
            taken_at: 0,
            changed: Vec::new(),
            listed: vec![false; n_columns],
        })
    }

    /// The parameters.
    pub fn params(&self) -> &BandParams {
        &self.params
    }

    /// Number of stored columns.
    pub fn column_count(&self) -> usize {
        self.columns.len()
    }

    /// Bytes the band holds (columns, their centres, the integrity of touched columns).
    pub fn memory_bytes(&self) -> usize {
        self.columns.len() * (std::mem::size_of::<Column>() + 16)
            + self.integrity.len() * std::mem::size_of::<[u16; 64]>()
            + self.rows.len() * std::mem::size_of::<[Option<Span>; 2]>()
    }

    /// Shell voxels at the start.
    pub fn shell_voxels(&self) -> u64 {
        self.shell_voxels
    }

    /// Shell and membrane voxels removed so far.
    pub fn removed_voxels(&self) -> (u64, u64) {
        (self.removed_shell, self.removed_membrane)
    }

    /// Volume removed so far, m³.
    pub fn removed_volume_m3(&self) -> f64 {
        (self.removed_shell + self.removed_membrane) as f64 * self.params.voxel_m.powi(3)
    }

    fn grid(&self, v: f64) -> i64 {
        floor_i64(v / self.params.voxel_m) + self.half
    }

    /// Index of the column containing (x, y), if stored.
    fn column_at(&self, x: f64, y: f64) -> Option<usize> {
        let (i, j) = (self.grid(x), self.grid(y));
        let row = self.rows.get(usize::try_from(j).ok()?)?;
        let i = u32::try_from(i).ok()?;
        row.iter()
            .flatten()
            .find(|s| i >= s.i_start && i < s.i_end)
            .map(|s| (s.first + i - s.i_start) as usize)
    }

    /// Calls `f(index)` for every stored column whose centre lies in the square
    /// [x0, x1] × [y0, y1].
    fn for_columns_in(&self, x0: f64, x1: f64, y0: f64, y1: f64, mut f: impl FnMut(usize)) {
        let d = self.params.voxel_m;
        let to_index = |v: f64| ceil_i64((v / d) - 0.5) + self.half;
        let to_index_hi = |v: f64| floor_i64((v / d) - 0.5) + self.half;
        let (j0, j1) = (to_index(y0).max(0), to_index_hi(y1).min(2 * self.half - 1));
        let (i0, i1) = (to_index(x0).max(0), to_index_hi(x1));
        for j in j0..=j1 {
            for span in self.rows[j as usize].iter().flatten() {
                let lo = i0.max(span.i_start as i64);
                let hi = i1.min(span.i_end as i64 - 1);
                for i in lo..=hi {
                    f((span.first as i64 + i - span.i_start as i64) as usize);
                }
            }
        }
    }

    /// Applies the burr (centre `c` in the drilling frame, radius `r`, its surface sliding at
    /// `surface_speed_m_per_s` where it meets the material) for `dt_s` seconds: wears the
    /// shell voxels inside it away, presses and wears the membrane, measures the contact.
    pub fn apply_burr(
        &mut self,
        c: Vector3<f64>,
        r: f64,
        dt_s: f64,
        surface_speed_m_per_s: f64,
    ) -> BurrContact {
        let d = self.params.voxel_m;
        let voxel_volume = d * d * d;
        let column_area = d * d;
        let damage_at = |rate: f64| (rate * dt_s * INTACT as f64).round().min(INTACT as f64) as u16;
        let shell_damage = damage_at(self.params.removal_rate_per_s(surface_speed_m_per_s));
        let suture_damage = damage_at(self.params.suture_removal_rate_per_s(surface_speed_m_per_s));
        let law = self.params.membrane;
        let mut out = BurrContact::default();
        let mut shell_direction = Vector3::zeros();
        let mut membrane_stiffness = 0.0;
        let (mut deepest_ratio, mut worn_ratio) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let centre_column = self.column_at(c.x, c.y);
        let mut changed_any = false;
        // Reuse one list of columns across calls: this runs every physics substep.
        let mut touched = std::mem::take(&mut self.touched);
        touched.clear();
        self.for_columns_in(c.x - r, c.x + r, c.y - r, c.y + r, |index| {
            touched.push(index)
        });
        for &index in &touched {
            let [x, y] = self.centres[index];
            let rho2 = (x - c.x).powi(2) + (y - c.y).powi(2);
            if rho2 >= r * r {
                continue;
            }
            let reach = (r * r - rho2).sqrt();
            let (bottom, top) = (c.z - reach, c.z + reach);
            let column = self.columns[index];
            let thickness = column.membrane_thickness as f64;
            // The membrane: pressed and worn within the gap of its top, never cut.
            let penetration = column.membrane_top_z - bottom;
            let compression = penetration + law.gap_m;
            if compression > 0.0 && thickness > 0.0 {
                let pressure = law.modulus_pa * compression.min(thickness) / thickness;
                let col = &mut self.columns[index];
                col.rub_s += dt_s as f32;
                col.wear_m += (law.wear_per_pa * pressure * surface_speed_m_per_s * dt_s) as f32;
                col.deepest_press_m = col.deepest_press_m.max(penetration as f32);
                out.force_n.z += pressure * column_area;
                if compression < thickness {
                    membrane_stiffness += law.modulus_pa / thickness * column_area;
                }
                let here = MembraneContact {
                    x_m: x,
                    y_m: y,
                    penetration_m: penetration,
                    rub_s: col.rub_s as f64,
                    wear_m: col.wear_m as f64,
                    deepest_press_m: col.deepest_press_m as f64,
                    thickness_m: thickness,
                };
                out.max_penetration_m = out.max_penetration_m.max(penetration);
                // Deepest and most worn are tracked apart: one column must not hide the
                // other's limit from the judge.
                if penetration / thickness > deepest_ratio {
                    deepest_ratio = penetration / thickness;
                    out.deepest_membrane = Some(here);
                }
                if here.wear_m / thickness > worn_ratio {
                    worn_ratio = here.wear_m / thickness;
                    out.most_worn = Some(here);
                }
            }
            let shell = column.filled & low_bits(column.n_shell as u32);
            if shell == 0 {
                continue;
            }
            // Layers whose centres are inside [bottom, top]: k ∈ [k_lo, k_hi].
            let k_lo = ceil_i64((bottom / d) - 0.5);
            let k_hi = floor_i64((top / d) - 0.5);
            let k_bottom = column.k_top as i64 - column.n_shell as i64 + 1;
            if Some(index) == centre_column {
                // Shell voxels below the burr's lowest point: layers k < k_lo, bits
                // b > k_top − k_lo.
                let b_from = (column.k_top as i64 - k_lo + 1).clamp(0, 64) as u32;
                out.shell_below_m = (shell & !low_bits(b_from)).count_ones() as f64 * d;
            }
            let (k_lo, k_hi) = (k_lo.max(k_bottom), k_hi.min(column.k_top as i64));
            if k_lo > k_hi {
                continue;
            }
            // Bits b = k_top − k, so b runs from k_top − k_hi to k_top − k_lo.
            let (b_lo, b_hi) = (
                (column.k_top as i64 - k_hi) as u32,
                (column.k_top as i64 - k_lo) as u32,
            );
            let mut inside = shell & bit_range(b_lo, b_hi);
            if inside == 0 {
                continue;
            }
            let slot = self.slot(index);
            if !self.listed[index] {
                self.listed[index] = true;
                self.changed.push(index as u32);
            }
            changed_any = true;
            let col = &mut self.columns[index];
            let damage = if column.suture {
                suture_damage
            } else {
                shell_damage
            };
            while inside != 0 {
                let b = inside.trailing_zeros();
                inside &= inside - 1;
                let k = column.k_top as i64 - b as i64;
                let voxel = Vector3::new(x, y, (k as f64 + 0.5) * d);
                let away = c - voxel;
                let norm = away.norm();
                if norm > 0.0 {
                    shell_direction += away / norm;
                }
                out.interference_m3 += voxel_volume;
                let health = &mut self.integrity[slot][b as usize];
                *health = health.saturating_sub(damage);
                if *health == 0 {
                    col.filled &= !(1u64 << b);
                    out.removed_voxels += 1;
                    self.removed_shell += 1;
                }
            }
        }
        self.touched = touched;
        if changed_any {
            self.generation += 1;
        }
        // Shell force: stiffness × interference along the mean outward direction.
        let count = out.interference_m3 / voxel_volume;
        if count > 0.0 {
            out.touches_shell = true;
            let direction = shell_direction / count;
            out.force_n += direction * self.params.contact_stiffness_n_per_m3 * out.interference_m3;
        }
        // The shell's share: the burr's whole projected area (the most a lift can free).
        out.stiffness_n_per_m =
            self.params.contact_stiffness_n_per_m3 * std::f64::consts::PI * r * r
                + membrane_stiffness;
        out
    }

    fn slot(&mut self, index: usize) -> usize {
        let column = &mut self.columns[index];
        if column.slot == NO_SLOT {
            column.slot = self.integrity.len() as u32;
            self.integrity.push([INTACT; 64]);
        }
        column.slot as usize
    }

    /// The square grid the columns sit on: (edge coordinate of its low corner in x and y,
    /// metres; column pitch; columns per side). Column (i, j) spans
    /// [edge + iΔ, edge + (i+1)Δ) × [edge + jΔ, edge + (j+1)Δ).
    pub fn grid_square(&self) -> (f64, f64, u32) {
        let d = self.params.voxel_m;
        (-(self.half as f64) * d, d, 2 * self.half as u32)
    }

    /// Writes the completion of every column touched so far into `out` (row-major over
    /// [`grid_square`](Self::grid_square), `side²` values). Entries of untouched columns and
    /// outside the annulus are left as they are: start from zeros and keep the buffer.
    pub fn completion_grid(&self, out: &mut [f32]) {
        let side = 2 * self.half as usize;
        for (j, row) in self.rows.iter().enumerate() {
            for span in row.iter().flatten() {
                for i in span.i_start..span.i_end {
                    let index = (span.first + i - span.i_start) as usize;
                    // Only the burr changes a column, and it gives it an integrity slot.
                    if self.columns[index].slot != NO_SLOT {
                        out[j * side + i as usize] = self.column_completion(index) as f32;
                    }
                }
            }
        }
    }

    /// This band's identity, for a copy of its completion ([`ChangedColumns::band`]).
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Counts the steps that changed a column's shell so far.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The columns whose shell changed since the last call, and the generations between.
    pub fn take_changed(&mut self) -> ChangedColumns {
        for &c in &self.changed {
            self.listed[c as usize] = false;
        }
        let out = ChangedColumns {
            band: self.id,
            since: self.taken_at,
            until: self.generation,
            columns: std::mem::take(&mut self.changed),
        };
        self.taken_at = self.generation;
        out
    }

    /// Writes the completion of `columns` into `out` (laid out as
    /// [`completion_grid`](Self::completion_grid)'s); the smallest rectangle of the grid that
    /// holds them, as (i, j) of its low corner and its width and height in columns.
    pub fn write_completion(&self, columns: &[u32], out: &mut [f32]) -> Option<[u32; 4]> {
        let side = 2 * self.half as usize;
        let d = self.params.voxel_m;
        let (mut lo, mut hi) = ([u32::MAX; 2], [0u32; 2]);
        for &index in columns {
            let [x, y] = self.centres[index as usize];
            // Column i has its centre at (i − half + 0.5)·Δ.
            let i = (x / d + self.half as f64 - 0.5).round() as u32;
            let j = (y / d + self.half as f64 - 0.5).round() as u32;
            out[j as usize * side + i as usize] = self.column_completion(index as usize) as f32;
            lo = [lo[0].min(i), lo[1].min(j)];
            hi = [hi[0].max(i), hi[1].max(j)];
        }
        (!columns.is_empty()).then(|| [lo[0], lo[1], hi[0] - lo[0] + 1, hi[1] - lo[1] + 1])
    }

    /// Removed fraction of the shell in the column containing (x, y), counting the lost
    /// integrity of voxels being cut; `None` outside the band.
    pub fn completion_at(&self, x: f64, y: f64) -> Option<f64> {
        self.column_at(x, y).map(|i| self.column_completion(i))
    }

    fn column_completion(&self, index: usize) -> f64 {
        let column = &self.columns[index];
        let n = column.n_shell as u32;
        if n == 0 {
            return 1.0;
        }
        let lost: f64 = (0..n)
            .map(|b| {
                if column.filled & (1 << b) == 0 {
                    1.0
                } else if column.slot == NO_SLOT {
                    0.0
                } else {
                    1.0 - self.integrity[column.slot as usize][b as usize] as f64 / INTACT as f64
                }
            })
            .sum();
        lost / n as f64
    }

    /// Remaining shell in the column containing (x, y), metres (present voxels × Δ).
    pub fn residual_shell_at(&self, x: f64, y: f64) -> Option<f64> {
        self.column_at(x, y).map(|i| {
            let c = &self.columns[i];
            (c.filled & low_bits(c.n_shell as u32)).count_ones() as f64 * self.params.voxel_m
        })
    }

    /// The completion of the path at an angle: the deepest cut (largest column completion)
    /// within `half_width_m` of the circle of radius `radius_m`, across the groove.
    pub fn completion_at_angle(&self, radius_m: f64, angle_rad: f64, half_width_m: f64) -> f64 {
        let (sin, cos) = angle_rad.sin_cos();
        self.radial_samples(radius_m, half_width_m)
            .filter_map(|r| self.completion_at(r * cos, r * sin))
            .fold(0.0, f64::max)
    }

    /// The thinnest shell left across the whole band at an angle, metres: where the patch
    /// would break along that radial line.
    pub fn residual_at_angle(&self, angle_rad: f64) -> f64 {
        let (sin, cos) = angle_rad.sin_cos();
        let (r0, r1) = (self.params.inner_radius_m, self.params.outer_radius_m);
        self.radial_samples(0.5 * (r0 + r1), 0.5 * (r1 - r0))
            .filter_map(|r| self.residual_shell_at(r * cos, r * sin))
            .fold(f64::INFINITY, f64::min)
    }

    fn radial_samples(&self, radius_m: f64, half_width_m: f64) -> impl Iterator<Item = f64> {
        let d = self.params.voxel_m;
        let steps = (half_width_m / d).ceil() as i64;
        (-steps..=steps).map(move |k| radius_m + k as f64 * d)
    }

    /// Centres of every removed shell voxel, drilling frame (for drawing the groove).
    pub fn removed_voxel_centres(&self) -> Vec<[f64; 3]> {
        let d = self.params.voxel_m;
        let mut out = Vec::new();
        for (column, &[x, y]) in self.columns.iter().zip(&self.centres) {
            let mut gone = !column.filled & low_bits(column.layers());
            while gone != 0 {
                let b = gone.trailing_zeros();
                gone &= gone - 1;
                out.push([x, y, (column.k_top as f64 - b as f64 + 0.5) * d]);
            }
        }
        out
    }

    /// The most worn place of the membrane for its thickness, if the burr touched it.
    pub fn most_worn(&self) -> Option<MembraneContact> {
        self.touched_most(
            |_| true,
            |c| c.wear_m / c.membrane_thickness.max(f32::MIN_POSITIVE),
        )
    }

    /// Where the burr touched the soft layer over a no-go region (a skull's sinus) longest,
    /// if it did anywhere.
    pub fn no_go_touched(&self) -> Option<MembraneContact> {
        self.touched_most(|c| c.no_go, |c| c.rub_s)
    }

    /// Of the columns `keep` selects whose membrane the burr touched, the one of greatest
    /// `score`.
    fn touched_most(
        &self,
        keep: impl Fn(&Column) -> bool,
        score: impl Fn(&Column) -> f32,
    ) -> Option<MembraneContact> {
        self.columns
            .iter()
            .zip(&self.centres)
            .filter(|(c, _)| c.rub_s > 0.0 && keep(c))
            .max_by(|a, b| score(a.0).total_cmp(&score(b.0)))
            .map(|(c, &[x, y])| MembraneContact {
                x_m: x,
                y_m: y,
                penetration_m: 0.0,
                rub_s: c.rub_s as f64,
                wear_m: c.wear_m as f64,
                deepest_press_m: c.deepest_press_m as f64,
                thickness_m: c.membrane_thickness as f64,
            })
    }
}

/// ⌈t⌉ as an integer, exactly as `t.ceil() as i64` for |t| < 2⁶³: x86-64's baseline has no
/// rounding instruction, and the libm call is a hot spot of a trial (see
/// docs/experiments/2026-12-17-simulator-checks.md).
#[inline]
fn ceil_i64(t: f64) -> i64 {
    let i = t as i64;
    if (i as f64) < t { i + 1 } else { i }
}

/// ⌊t⌋ as an integer, exactly as `t.floor() as i64` for |t| < 2⁶³ (see [`ceil_i64`]).
#[inline]
fn floor_i64(t: f64) -> i64 {
    let i = t as i64;
    if (i as f64) > t { i - 1 } else { i }
}

/// The lowest `n` bits set (n ≤ 64).
fn low_bits(n: u32) -> u64 {
    if n == 0 { 0 } else { bit_range(0, n - 1) }
}

/// Bits lo..=hi set (hi < 64).
fn bit_range(lo: u32, hi: u32) -> u64 {
    if lo > hi {
        return 0;
    }
    let upper = if hi >= 63 {
        u64::MAX
    } else {
        (1u64 << (hi + 1)) - 1
    };
    upper & !((1u64 << lo) - 1)
}

/// The voxels of one column: those whose centres lie between the membrane's underside and
/// the outer surface.
fn voxelise(g: &ColumnGeometry, d: f64) -> Result<Column, BandError> {
    // Layer k holds material when its centre (k + ½)Δ is inside the layer.
    let first = |z: f64| ((z / d) - 0.5).ceil() as i64;
    let last = |z: f64| ((z / d) - 0.5).floor() as i64;
    let k_top = last(g.outer_z);
    let k_membrane_top = last(g.membrane_top_z);
    let k_bottom = first(g.membrane_bottom_z);
    let n_shell = k_top - k_membrane_top;
    let n_membrane = k_membrane_top - k_bottom + 1;
    let layers = n_shell + n_membrane.max(0);
    if layers > 64 {
        return Err(BandError::TooManyLayers {
            layers,
            voxel_um: d * 1e6,
        });
    }
    Ok(Column {
        k_top: k_top as i32,
        n_shell: n_shell.max(0) as u8,
        n_membrane: n_membrane.max(0) as u8,
        filled: low_bits(layers.max(0) as u32),
        membrane_top_z: g.membrane_top_z,
        membrane_thickness: (g.membrane_top_z - g.membrane_bottom_z) as f32,
        suture: g.suture,
        no_go: g.no_go,
        slot: NO_SLOT,
        rub_s: 0.0,
        wear_m: 0.0,
        deepest_press_m: f32::NEG_INFINITY,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::platform::MembraneLimits;
    use std::f64::consts::PI;
    use trepan_core::outcome::{RuptureCause, RuptureKind};

    /// The scenario default's limits: torn 0.35 of the thickness deep, worn through at half.
    const LIMITS: MembraneLimits = MembraneLimits {
        penetration_fraction: 0.35,
        wear_fraction: 0.5,
    };

    fn flat(shell: f64, membrane: f64) -> impl FnMut(f64, f64) -> Option<ColumnGeometry> {
        move |_, _| {
            Some(ColumnGeometry {
                outer_z: 0.0,
                membrane_top_z: -shell,
                membrane_bottom_z: -shell - membrane,
                suture: false,
                no_go: false,
            })
        }
    }

    const STIFFNESS: f64 = 1e9;
    const LAW: MembraneLaw = MembraneLaw {
        modulus_pa: 10e6,
        wear_per_pa: 12e-12,
        gap_m: 10e-6,
    };

    /// A band whose shell voxels go after 1/rate s of contact at 1 m/s.
    fn params(rate: f64) -> BandParams {
        BandParams {
            voxel_m: 20e-6,
            inner_radius_m: 7e-3,
            outer_radius_m: 9e-3,
            removal_m2_per_n: rate / STIFFNESS,
            suture_removal_m2_per_n: rate / STIFFNESS,
            contact_stiffness_n_per_m3: STIFFNESS,
            membrane: LAW,
        }
    }

    #[test]
    fn flat_shell_voxelises_to_the_expected_layers() {
        let band = Band::new(params(1e6), flat(0.32e-3, 0.08e-3)).unwrap();
        let area = PI * (9e-3f64.powi(2) - 7e-3f64.powi(2));
        let expected = (area / 4e-10).round() as i64;
        let got = band.column_count() as i64;
        assert!(
            (got - expected).abs() < expected / 100,
            "{got} vs {expected}"
        );
        assert_eq!(band.shell_voxels(), band.column_count() as u64 * 16);
        assert_eq!(band.completion_at(8e-3, 0.0), Some(0.0));
        assert_eq!(
            band.completion_at(0.0, 0.0),
            None,
            "inside the annulus hole"
        );
        assert!((band.residual_at_angle(1.0) - 0.32e-3).abs() < 1e-12);
    }

    #[test]
    fn a_suture_wears_under_its_own_law() {
        // Half the band (x < 8 mm) is suture.
        let geometry = |x: f64, _: f64| {
            Some(ColumnGeometry {
                outer_z: 0.0,
                membrane_top_z: -0.3e-3,
                membrane_bottom_z: -0.38e-3,
                suture: x < 8e-3,
                no_go: false,
            })
        };
        let rate = 2e3;
        let r = 0.25e-3;
        // The same press at x = 8.5 mm (bone) and 7.5 mm (suture), symmetric on the grid.
        let press = |band: &mut Band, x: f64, steps: usize, dt_s: f64| {
            let before = band.removed_voxels().0;
            for _ in 0..steps {
                band.apply_burr(Vector3::new(x, 0.0, 0.15e-3), r, dt_s, 1.0);
            }
            band.removed_voxels().0 - before
        };
        // Worn three times as fast: 0.2 ms of contact takes 0.4 of a bone voxel's integrity
        // and 1.2 of a suture's.
        let faster = BandParams {
            suture_removal_m2_per_n: 3.0 * rate / STIFFNESS,
            ..params(rate)
        };
        let mut band = Band::new(faster, geometry).unwrap();
        assert_eq!(press(&mut band, 8.5e-3, 2, 1e-4), 0, "bone keeps 0.6");
        let cut = press(&mut band, 7.5e-3, 2, 1e-4);
        assert!(cut > 100, "the suture's voxels in the burr go: {cut}");
        // With equal laws a suture is bone.
        let mut equal = Band::new(params(rate), geometry).unwrap();
        let bone = press(&mut equal, 8.5e-3, 2, 1e-3);
        assert!(bone > 100);
        assert_eq!(bone, press(&mut equal, 7.5e-3, 2, 1e-3));
    }

    #[test]
    fn straight_sweep_removes_the_swept_volume() {
        // A slab thicker than the burr, the burr centred in it: the removed volume is the
        // capsule swept by the sphere, πr²ℓ + 4/3 πr³.
        let mut band = Band::new(params(1e9), flat(1.0e-3, 0.1e-3)).unwrap();
        let r = 0.25e-3;
        let (start, length) = (Vector3::new(8e-3, -1e-3, -0.5e-3), 2e-3);
        let steps = 400;
        for k in 0..=steps {
            let c = start + Vector3::new(0.0, length * k as f64 / steps as f64, 0.0);
            band.apply_burr(c, r, 1e-3, 1.0);
        }
        let analytic = PI * r * r * length + 4.0 / 3.0 * PI * r.powi(3);
        let removed = band.removed_volume_m3();
        let error = (removed - analytic).abs() / analytic;
        assert!(
            error < 0.05,
            "removed {removed:e} vs {analytic:e} ({:.2} %)",
            error * 100.0
        );
        // Removed voxels never come back: sweeping again removes nothing.
        let before = band.removed_voxels();
        for k in 0..=steps {
            let c = start + Vector3::new(0.0, length * k as f64 / steps as f64, 0.0);
            assert_eq!(band.apply_burr(c, r, 1e-3, 1.0).removed_voxels, 0);
        }
        assert_eq!(band.removed_voxels(), before);
    }

    #[test]
    fn removal_takes_one_over_rate_seconds_and_follows_the_surface_speed() {
        let mut band = Band::new(params(10.0), flat(0.32e-3, 0.08e-3)).unwrap();
        let c = Vector3::new(8e-3, 0.0, 0.1e-3);
        // The burr bottom at −0.15 mm: 7 top layers under it, for 0.09 s (< 0.1 s): nothing goes.
        for _ in 0..9 {
            assert_eq!(band.apply_burr(c, 0.25e-3, 0.01, 1.0).removed_voxels, 0);
        }
        let partial = band.completion_at(8e-3, 0.0).unwrap();
        assert!(partial > 0.3 && partial < 0.45, "{partial}");
        let contact = band.apply_burr(c, 0.25e-3, 0.011, 1.0);
        assert!(contact.removed_voxels > 0);
        assert!(
            contact.force_n.z > 0.0,
            "the shell pushes the burr up: {:?}",
            contact.force_n
        );
        assert!(contact.touches_shell && contact.stiffness_n_per_m > 0.0);
        let c_done = band.completion_at(8e-3, 0.0).unwrap();
        assert!((c_done - 7.0 / 16.0).abs() < 1e-9, "{c_done}");
        // Under the burr's lowest point 9 of the 16 shell layers are left.
        assert!(
            (contact.shell_below_m - 9.0 * 20e-6).abs() < 1e-12,
            "{}",
            contact.shell_below_m
        );
        // At half the surface speed the same cut takes twice as long.
        let mut slow = Band::new(params(10.0), flat(0.32e-3, 0.08e-3)).unwrap();
        for _ in 0..19 {
            assert_eq!(slow.apply_burr(c, 0.25e-3, 0.01, 0.5).removed_voxels, 0);
        }
        assert!(slow.apply_burr(c, 0.25e-3, 0.011, 0.5).removed_voxels > 0);
    }

    /// A flat shell cut through along y at x = 8 mm, the burr's bottom at the membrane's top.
    fn cut_through() -> (Band, f64) {
        let mut band = Band::new(params(1e9), flat(0.32e-3, 0.08e-3)).unwrap();
        let z = -0.32e-3 + 0.25e-3;
        for k in 0..=500 {
            band.apply_burr(
                Vector3::new(8e-3, -1e-3 + k as f64 * 4e-6, z),
                0.25e-3,
                1e-3,
                1.0,
            );
        }
        assert_eq!(band.completion_at(8e-3, 0.0), Some(1.0));
        (band, z)
    }

    /// One lap's pass over the finished groove at burr height `z`, at 2 mm/s and 0.64 m/s of
    /// surface speed; returns the membrane contacts seen.
    fn pass(band: &mut Band, z: f64, dt: f64) -> Vec<BurrContact> {
        let speed = 2e-3;
        let steps = (1.6e-3 / (speed * dt)) as usize;
        (0..=steps)
            .map(|k| {
                let y = -0.8e-3 + k as f64 * speed * dt;
                band.apply_burr(Vector3::new(8e-3, y, z), 0.25e-3, dt, 0.64)
            })
            .collect()
    }

    #[test]
    fn the_membrane_is_pressed_not_cut() {
        let (mut band, z) = cut_through();
        // 30 µm into the 80 µm membrane: the burr, wider there, first clears the groove's
        // walls; then only the membrane pushes back, as an elastic foundation.
        let press = Vector3::new(8e-3, 0.0, z - 30e-6);
        band.apply_burr(press, 0.25e-3, 1.0, 0.64);
        let contact = band.apply_burr(press, 0.25e-3, 0.1, 0.64);
        assert_eq!(
            band.removed_voxels().1,
            0,
            "membrane voxels are never removed"
        );
        assert_eq!(contact.removed_voxels, 0);
        assert!(!contact.touches_shell);
        let deepest = contact.deepest_membrane.unwrap();
        // The column centres nearest the burr's axis are 10 µm off in x and y.
        let rho2 = 2.0 * 10e-6f64.powi(2);
        let expected = 30e-6 - (0.25e-3 - (0.25e-3f64.powi(2) - rho2).sqrt());
        assert!(
            (deepest.penetration_m - expected).abs() < 1e-9,
            "{deepest:?}"
        );
        assert!((deepest.thickness_m - 80e-6).abs() < 1e-10, "{deepest:?}");
        // Its force: the pressure E·(penetration + gap)/t over the columns in reach.
        let centre = 10e6 * (expected + 10e-6) / 80e-6 * 4e-10;
        assert!(
            contact.force_n.z > centre && contact.force_n.z < 1.0,
            "{:?}",
            contact.force_n
        );
        assert!(contact.stiffness_n_per_m > 0.0);
    }

    #[test]
    fn wear_accumulates_lap_after_lap_at_a_finished_point() {
        let (mut band, z) = cut_through();
        let dt = 1.0 / 240.0;
        let wear = |band: &Band| {
            let c = band.column_at(8e-3 + 10e-6, 10e-6).unwrap();
            band.columns[c].wear_m as f64
        };
        let mut laps = Vec::new();
        let before = wear(&band);
        for _ in 0..5 {
            pass(&mut band, z, dt);
            laps.push(wear(&band));
        }
        let first = laps[0] - before;
        assert!(
            first > 0.0,
            "the held burr wears the membrane within the gap"
        );
        // The analytic wear of one pass at the column nearest the path: wear·E/t·v ∫ (gap −
        // (r − √(r² − ρ² − y²)))⁺ dy / speed, with the burr's bottom at the membrane's top
        // minus the column's offset.
        let (r, rho, g) = (0.25e-3, 10e-6, 10e-6);
        let n = 200_000;
        let integral: f64 = (0..n)
            .map(|k| {
                let y = -0.3e-3 + 0.6e-3 * (k as f64 + 0.5) / n as f64;
                let reach2 = r * r - rho * rho - y * y;
                if reach2 <= 0.0 {
                    return 0.0;
                }
                // The membrane's top is 0.32 mm below the surface, the burr centre r above it.
                let penetration = reach2.sqrt() - r;
                (penetration + g).clamp(0.0, 80e-6) * 0.6e-3 / n as f64
            })
            .sum();
        let analytic = 12e-12 * 10e6 / 80e-6 * 0.64 * integral / 2e-3;
        assert!(
            (first - analytic).abs() / analytic < 0.03,
            "one pass wore {first:e} m, analytic {analytic:e} m"
        );
        // Lap after lap the same amount: wear does not move the membrane out of reach.
        for pair in laps.windows(2) {
            let lap = pair[1] - pair[0];
            assert!((lap - first).abs() / first < 0.02, "{lap:e} vs {first:e}");
        }
    }

    #[test]
    fn a_finished_point_held_at_its_depth_ruptures_by_rubbing_after_enough_laps() {
        let (mut band, z) = cut_through();
        let dt = 1.0 / 240.0;
        // Not by penetration: the burr's bottom is at the membrane's top.
        let cut_wear = band.most_worn().unwrap().wear_m;
        let mut ruptured_on = None;
        let mut per_lap = 0.0;
        for lap in 1..=400 {
            let before = band.most_worn().map_or(0.0, |w| w.wear_m);
            for contact in pass(&mut band, z, dt) {
                if let Some((kind, at)) = LIMITS.rupture(&contact) {
                    assert_eq!(kind, RuptureKind::Rubbing, "{at:?}");
                    ruptured_on.get_or_insert(lap);
                }
            }
            per_lap = band.most_worn().unwrap().wear_m - before;
            if ruptured_on.is_some() {
                break;
            }
        }
        let lap = ruptured_on.expect("rubbing must wear through a held membrane");
        // It goes when half of the 80 µm membrane is worn: after 40 µm / (wear per lap) laps.
        let expected = ((0.5 * 80e-6 - cut_wear) / per_lap).ceil() as i64;
        assert!(
            (lap as i64 - expected).abs() <= 1,
            "ruptured on lap {lap}, expected {expected}"
        );
        assert!(lap > 3, "one pass must not wear it through ({lap})");
        // Held at the membrane's top, never pressed: the paper's tilt failure.
        let at = band.most_worn().unwrap();
        // (Its deepest is a column centre's sag below the burr's lowest point, under 1 µm.)
        assert!(
            at.deepest_press_m <= 0.0 && at.deepest_press_m > -1e-6,
            "{at:?}"
        );
        let gap = band.params().membrane.gap_m;
        assert_eq!(
            RuptureCause::of(at.deepest_press_m, gap),
            RuptureCause::Held
        );
    }

    #[test]
    fn a_finished_point_lowered_on_ruptures_as_over_drilled() {
        let (mut band, z) = cut_through();
        let dt = 1.0 / 240.0;
        let gap = band.params().membrane.gap_m;
        // A planner reading the finished point as unfinished lowers it on, lap after lap.
        let step = 4e-6;
        for lap in 1..=20 {
            let depth = step * lap as f64;
            for contact in pass(&mut band, z - depth, dt) {
                if let Some((_, at)) = LIMITS.rupture(&contact) {
                    assert!(
                        at.deepest_press_m > gap && at.deepest_press_m <= depth + 1e-9,
                        "lap {lap}: {at:?}"
                    );
                    assert_eq!(
                        RuptureCause::of(at.deepest_press_m, gap),
                        RuptureCause::OverDrilled
                    );
                    return;
                }
            }
        }
        panic!("lowered 80 µm over 20 laps, the membrane must break");
    }

    #[test]
    fn penetration_beyond_its_share_of_the_thickness_ruptures() {
        let (mut band, z) = cut_through();
        // 0.35 × 80 µm = 28 µm: 25 µm holds, 31 µm tears.
        let held = band.apply_burr(Vector3::new(8e-3, 0.0, z - 25e-6), 0.25e-3, 1e-3, 0.64);
        assert_eq!(LIMITS.rupture(&held), None);
        let torn = band.apply_burr(Vector3::new(8e-3, 0.0, z - 31e-6), 0.25e-3, 1e-3, 0.64);
        let (kind, at) = LIMITS.rupture(&torn).unwrap();
        assert_eq!(kind, RuptureKind::Penetration);
        assert!(
            at.penetration_m > 28e-6 && at.penetration_m < 31e-6,
            "{at:?}"
        );
    }

    #[test]
    fn integer_rounding_matches_libm() {
        let mut values = vec![0.0, -0.0, 0.5, -0.5, 2.5, -2.5, 1e15 + 0.5, -1e15 - 0.5];
        values.extend([f64::EPSILON, -f64::EPSILON, 1.0 - f64::EPSILON]);
        // Layer indices: heights around zero in 20 µm voxels, with the −0.5 of a centre.
        values.extend((-20_000..20_000).map(|k| k as f64 * 1.37e-6 / 20e-6 - 0.5));
        for t in values {
            assert_eq!(ceil_i64(t), t.ceil() as i64, "ceil {t:e}");
            assert_eq!(floor_i64(t), t.floor() as i64, "floor {t:e}");
        }
    }

    #[test]
    fn bit_ranges() {
        assert_eq!(bit_range(0, 0), 1);
        assert_eq!(bit_range(2, 4), 0b11100);
        assert_eq!(bit_range(0, 63), u64::MAX);
        assert_eq!(bit_range(5, 4), 0);
    }
}
