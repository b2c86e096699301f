//! LAMMPS text dumps (`dump custom`, plain or gzipped), frame by frame.
//!
//! A frame is the block
//!
//! ```text
//! ITEM: TIMESTEP
//! 1000
//! ITEM: NUMBER OF ATOMS
//! 1240
//! ITEM: BOX BOUNDS xy xz yz pp pp pp
//! xlo_bound xhi_bound xy
//! ylo_bound yhi_bound xz
//! zlo_bound zhi_bound yz
//! ITEM: ATOMS id type x y vx vy
//! 1 1 0.25 -3.5 1e-4 2e-5
//! ...
//! ```
//!
//! (an orthogonal box has two numbers per bounds line and no tilt). Positions
//! may be `x y`, scaled `xs ys`, or unwrapped `xu yu` / `xsu ysu`; `vx vy`
//! are optional, other columns are ignored. Every error names the line.

use flate2::read::MultiGzDecoder;
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// Something wrong with a dump, at a line (1-based; 0: the file itself).
#[derive(Debug, thiserror::Error)]
#[error("{}{}: {message}", path.display(), at_line(*line))]
pub struct DumpError {
    pub path: PathBuf,
    pub line: usize,
    pub message: String,
}

/// ":N" for a line, nothing for the file as a whole (line 0).
pub(crate) fn at_line(line: usize) -> String {
    if line == 0 {
        String::new()
    } else {
        format!(":{line}")
    }
}

/// The simulation box of one frame, as LAMMPS holds it: the origin
/// `(xlo, ylo)`, edge vectors `a = (xhi - xlo, 0)` and `b = (xy, yhi - ylo)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LammpsBox {
    pub xlo: f64,
    pub xhi: f64,
    pub ylo: f64,
    pub yhi: f64,
    /// The tilt factor (0 for an orthogonal box).
    pub xy: f64,
}

impl LammpsBox {
    pub fn lx(&self) -> f64 {
        self.xhi - self.xlo
    }
    pub fn ly(&self) -> f64 {
        self.yhi - self.ylo
    }
    /// Fractional (LAMMPS's "lamda") coordinates of a position.
    pub fn fractional(&self, x: f64, y: f64) -> (f64, f64) {
        let f2 = (y - self.ylo) / self.ly();
        ((x - self.xlo - f2 * self.xy) / self.lx(), f2)
    }
}

/// One frame, its atoms sorted by id.
#[derive(Clone, Debug, PartialEq)]
pub struct DumpFrame {
    pub timestep: u64,
    /// The line of its `ITEM: TIMESTEP`.
    pub line: usize,
    pub cell: LammpsBox,
    pub id: Vec<u64>,
    pub kind: Vec<u32>,
    /// Positions (Cartesian; scaled columns are converted).
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Velocities, where the dump has `vx vy`.
    pub v: Option<(Vec<f64>, Vec<f64>)>,
}

/// Where the wanted columns of `ITEM: ATOMS` are.
struct Columns {
    count: usize,
    id: usize,
    kind: usize,
    x: usize,
    y: usize,
    scaled: bool,
    v: Option<(usize, usize)>,
}

impl Columns {
    fn parse(names: &[&str]) -> Result<Self, String> {
        let find = |n: &str| names.iter().position(|c| *c == n);
        let need = |n: &str| {
            find(n).ok_or_else(|| {
                format!(
                    "the ATOMS line has no `{n}` column (it has: {}); durian needs `id type x y` \
                     (or xs ys, xu yu), optionally `vx vy`",
                    names.join(" ")
                )
            })
        };
        let (id, kind) = (need("id")?, need("type")?);
        let pos = [
            ("x", "y", false),
            ("xu", "yu", false),
            ("xs", "ys", true),
            ("xsu", "ysu", true),
        ]
        .into_iter()
        .find_map(|(a, b, s)| Some((find(a)?, find(b)?, s)));
        let Some((x, y, scaled)) = pos else {
            return Err(format!(
                "the ATOMS line has no positions (x y, xu yu, xs ys or xsu ysu; it has: {})",
                names.join(" ")
            ));
        };
        let v = match (find("vx"), find("vy")) {
            (Some(a), Some(b)) => Some((a, b)),
            (None, None) => None,
            _ => return Err("the ATOMS line has only one of vx and vy".into()),
        };
        Ok(Self {
            count: names.len(),
            id,
            kind,
            x,
            y,
            scaled,
            v,
        })
    }
}

/// Frames of a dump, in file order.
pub struct DumpReader {
    path: PathBuf,
    lines: Box<dyn BufRead>,
    line: usize,
    buf: String,
}

impl DumpReader {
    /// Opens a dump, gzipped or not (told by its first two bytes).
    pub fn open(path: impl AsRef<Path>) -> Result<Self, DumpError> {
        let path = path.as_ref().to_path_buf();
        let fail = |e: std::io::Error| DumpError {
            path: path.clone(),
            line: 0,
            message: format!("cannot read it: {e}"),
        };
        let file = BufReader::new(File::open(&path).map_err(fail)?);
        let lines: Box<dyn BufRead> = if is_gzip(&path) {
            Box::new(BufReader::new(MultiGzDecoder::new(file)))
        } else {
            Box::new(file)
        };
        Ok(Self::from_reader(path, lines))
    }

    pub fn from_reader(path: PathBuf, lines: Box<dyn BufRead>) -> Self {
        Self {
            path,
            lines,
            line: 0,
            buf: String::new(),
        }
    }

    fn error(&self, line: usize, message: impl Into<String>) -> DumpError {
        DumpError {
            path: self.path.clone(),
            line,
            message: message.into(),
        }
    }

    /// The next line without its end, or None at the end of the file.
    fn next_line(&mut self) -> Result<Option<&str>, DumpError> {
        self.buf.clear();
        let read = self.lines.read_line(&mut self.buf).map_err(|e| DumpError {
            path: self.path.clone(),
            line: self.line + 1,
            message: format!(
                "cannot read it as text ({e}): not a LAMMPS text dump, or a damaged gzip stream"
            ),
        })?;
        if read == 0 {
            return Ok(None);
        }
        self.line += 1;
        Ok(Some(self.buf.trim_end_matches(['\n', '\r'])))
    }

    fn expect_line(&mut self, what: &str) -> Result<String, DumpError> {
        let at = self.line + 1;
        match self.next_line()? {
            Some(l) => Ok(l.to_owned()),
            None => Err(self.error(
                at,
                format!("the file ends where {what} should be (truncated?)"),
            )),
        }
    }

    fn numbers(&self, text: &str, want: usize, what: &str) -> Result<Vec<f64>, DumpError> {
        let v: Result<Vec<f64>, _> = text.split_whitespace().map(str::parse::<f64>).collect();
        match v {
            Ok(v) if v.len() == want => Ok(v),
            _ => Err(self.error(
                self.line,
                format!("want {want} numbers ({what}), found {text:?}"),
            )),
        }
    }

    /// The next frame, None at the end of the file.
    pub fn next_frame(&mut self) -> Result<Option<DumpFrame>, DumpError> {
        // Blank lines between frames are tolerated.
        let first = loop {
            match self.next_line()? {
                None => return Ok(None),
                Some(l) if l.trim().is_empty() => continue,
                Some(l) => break l.trim().to_owned(),
            }
        };
        let line = self.line;
        if first != "ITEM: TIMESTEP" {
            return Err(self.error(
                line,
                format!("want `ITEM: TIMESTEP`, found {first:?} (not a LAMMPS text dump?)"),
            ));
        }
        let t = self.expect_line("the timestep")?;
        let timestep = t.trim().parse::<u64>().map_err(|_| {
            self.error(
                self.line,
                format!("the timestep {t:?} is not a whole number"),
            )
        })?;
        let (mut n, mut cell) = (None, None);
        let columns = loop {
            let item = self.expect_line("the next ITEM")?;
            let item = item.trim();
            if let Some(rest) = item.strip_prefix("ITEM: ATOMS") {
                let names: Vec<&str> = rest.split_whitespace().collect();
                break Columns::parse(&names).map_err(|m| self.error(self.line, m))?;
            } else if item == "ITEM: NUMBER OF ATOMS" {
                let t = self.expect_line("the number of atoms")?;
                n = Some(t.trim().parse::<usize>().map_err(|_| {
                    self.error(
                        self.line,
                        format!("the number of atoms {t:?} is not a whole number"),
                    )
                })?);
            } else if let Some(rest) = item.strip_prefix("ITEM: BOX BOUNDS") {
                cell = Some(self.bounds(rest)?);
            } else if item.starts_with("ITEM:") {
                // ITEM: UNITS, ITEM: TIME: one value line each.
                self.expect_line(item)?;
            } else {
                return Err(self.error(self.line, format!("want an ITEM line, found {item:?}")));
            }
        };
        let n =
            n.ok_or_else(|| self.error(self.line, "no ITEM: NUMBER OF ATOMS before the atoms"))?;
        let cell =
            cell.ok_or_else(|| self.error(self.line, "no ITEM: BOX BOUNDS before the atoms"))?;
        let mut rows: Vec<(u64, u32, f64, f64, f64, f64, usize)> = Vec::with_capacity(n);
        for _ in 0..n {
            let text = self.expect_line(&format!("atom {} of {n}", rows.len() + 1))?;
            let tokens: Vec<&str> = text.split_whitespace().collect();
            if tokens.len() != columns.count {
                return Err(self.error(
                    self.line,
                    format!(
                        "want {} columns as the ATOMS line names, found {} (a frame with fewer atoms than it says?)",
                        columns.count,
                        tokens.len()
                    ),
                ));
            }
            let number = |k: usize, what: &str| {
                tokens[k].parse::<f64>().map_err(|_| {
                    self.error(self.line, format!("{what} {:?} is not a number", tokens[k]))
                })
            };
            let id = tokens[columns.id].parse::<u64>().map_err(|_| {
                self.error(
                    self.line,
                    format!("the id {:?} is not a whole number", tokens[columns.id]),
                )
            })?;
            let kind = tokens[columns.kind].parse::<u32>().map_err(|_| {
                self.error(
                    self.line,
                    format!("the type {:?} is not a whole number", tokens[columns.kind]),
                )
            })?;
            let (mut x, mut y) = (number(columns.x, "x")?, number(columns.y, "y")?);
            if columns.scaled {
                (x, y) = (
                    cell.xlo + x * cell.lx() + y * cell.xy,
                    cell.ylo + y * cell.ly(),
                );
            }
            let (vx, vy) = match columns.v {
                Some((a, b)) => (number(a, "vx")?, number(b, "vy")?),
                None => (0.0, 0.0),
            };
            rows.push((id, kind, x, y, vx, vy, self.line));
        }
        rows.sort_by_key(|r| r.0);
        if let Some(w) = rows.windows(2).find(|w| w[0].0 == w[1].0) {
            let (a, b) = (w[0].6.min(w[1].6), w[0].6.max(w[1].6));
            return Err(self.error(
                b,
                format!(
                    "atom id {} appears twice in this frame (also line {a})",
                    w[0].0
                ),
            ));
        }
        let mut f = DumpFrame {
            timestep,
            line,
            cell,
            id: rows.iter().map(|r| r.0).collect(),
            kind: rows.iter().map(|r| r.1).collect(),
            x: rows.iter().map(|r| r.2).collect(),
            y: rows.iter().map(|r| r.3).collect(),
            v: None,
        };
        if columns.v.is_some() {
            f.v = Some((
                rows.iter().map(|r| r.4).collect(),
                rows.iter().map(|r| r.5).collect(),
            ));
        }
        Ok(Some(f))
    }

    /// The three lines after `ITEM: BOX BOUNDS` (`rest` is the header's tail).
    fn bounds(&mut self, rest: &str) -> Result<LammpsBox, DumpError> {
        let triclinic = rest.split_whitespace().take(3).eq(["xy", "xz", "yz"]);
        let want = if triclinic { 3 } else { 2 };
        let mut lines = [[0.0; 3]; 3];
        for (k, what) in ["x bounds", "y bounds", "z bounds"].iter().enumerate() {
            let text = self.expect_line(what)?;
            let v = self.numbers(&text, want, what)?;
            lines[k][..want].copy_from_slice(&v);
        }
        let [[xlo_b, xhi_b, xy], [ylo_b, yhi_b, xz], [_, _, yz]] = lines;
        if xz != 0.0 || yz != 0.0 {
            return Err(self.error(
                self.line,
                format!("the box tilts out of the plane (xz = {xz}, yz = {yz}); durian's cells are 2D, sheared in xy"),
            ));
        }
        // The dump gives the bounding box of the tilted cell.
        let (lo, hi) = (0f64.min(xy), 0f64.max(xy));
        let cell = LammpsBox {
            xlo: xlo_b - lo,
            xhi: xhi_b - hi,
            ylo: ylo_b,
            yhi: yhi_b,
            xy,
        };
        if !(cell.lx() > 0.0 && cell.ly() > 0.0) {
            return Err(self.error(self.line, format!("an empty box: {cell:?}")));
        }
        Ok(cell)
    }
}

impl Iterator for DumpReader {
    type Item = Result<DumpFrame, DumpError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame().transpose()
    }
}

/// The timestep of the last frame of a dump, from its `ITEM: TIMESTEP`
/// lines alone (0 for a dump without one; the reader then says why).
pub fn last_timestep(path: &Path) -> Result<u64, DumpError> {
    let mut r = DumpReader::open(path)?;
    let mut last = 0;
    while let Some(line) = r.next_line()? {
        let timestep_follows = line.trim() == "ITEM: TIMESTEP";
        if timestep_follows && let Some(t) = r.next_line()? {
            last = t.trim().parse().unwrap_or(last);
        }
    }
    Ok(last)
}

/// Reads all of a (small) dump given as text, for tests.
pub fn read_str(text: &str) -> Result<Vec<DumpFrame>, DumpError> {
    let bytes = text.as_bytes().to_vec();
    let reader: Box<dyn BufRead> = Box::new(BufReader::new(std::io::Cursor::new(bytes)));
    DumpReader::from_reader(PathBuf::from("<text>"), reader).collect()
}

/// Whether a file starts as a gzip stream does.
pub fn is_gzip(path: &Path) -> bool {
    let mut magic = [0u8; 2];
    File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok_and(|_| magic == [0x1f, 0x8b])
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRAME: &str = "ITEM: TIMESTEP
100
ITEM: NUMBER OF ATOMS
3
ITEM: BOX BOUNDS xy xz yz pp pp pp
-5.5 5.0 -0.5
-5.0 5.0 0.0
-0.5 0.5 0.0
ITEM: ATOMS id type x y vx vy
3 2 1.0 2.0 0.1 0.2
1 1 -1.0 -2.0 0.3 0.4
2 1 0.0 0.0 0.5 0.6
";

    #[test]
    fn a_triclinic_frame_is_read_with_its_true_box_and_atoms_by_id() {
        let f = &read_str(FRAME).unwrap()[0];
        assert_eq!(f.timestep, 100);
        // xlo_bound = xlo + min(0, xy): the box itself is [-5, 5).
        assert_eq!(
            f.cell,
            LammpsBox {
                xlo: -5.0,
                xhi: 5.0,
                ylo: -5.0,
                yhi: 5.0,
                xy: -0.5
            }
        );
        assert_eq!(f.id, [1, 2, 3]);
        assert_eq!(f.kind, [1, 1, 2]);
        assert_eq!(f.x, [-1.0, 0.0, 1.0]);
        assert_eq!(f.v.as_ref().unwrap().1, [0.4, 0.6, 0.2]);
    }

    #[test]
    fn scaled_coordinates_are_fractional_in_the_tilted_box() {
        let text = FRAME
            .replace("x y vx vy", "xs ys")
            .replace("3 2 1.0 2.0 0.1 0.2", "3 2 0.5 1.0")
            .replace("1 1 -1.0 -2.0 0.3 0.4", "1 1 0.0 0.0")
            .replace("2 1 0.0 0.0 0.5 0.6", "2 1 0.25 0.5");
        let f = &read_str(&text).unwrap()[0];
        assert!(f.v.is_none());
        // x = xlo + xs lx + ys xy, y = ylo + ys ly.
        assert_eq!(f.x, [-5.0, -5.0 + 2.5 - 0.25, -5.0 + 5.0 - 0.5]);
        assert_eq!(f.y, [-5.0, 0.0, 5.0]);
        assert_eq!(f.cell.fractional(f.x[1], f.y[1]), (0.25, 0.5));
    }

    #[test]
    fn malformed_dumps_are_refused_naming_the_line() {
        let err = |text: &str| read_str(text).unwrap_err().to_string();
        let e = err(&FRAME.replace("id type x y vx vy", "id type vx vy"));
        assert!(e.contains("<text>:9:") && e.contains("no positions"), "{e}");
        let e = err(&FRAME.replace("id type", "type"));
        assert!(e.contains(":9:") && e.contains("no `id` column"), "{e}");
        let e = err(&FRAME.replace("2 1 0.0 0.0 0.5 0.6", "1 1 0.0 0.0 0.5 0.6"));
        assert!(
            e.contains(":12:") && e.contains("atom id 1 appears twice") && e.contains("line 11"),
            "{e}"
        );
        let e = err(&FRAME.replace("2 1 0.0 0.0 0.5 0.6", "2 1 0.0 0.5 0.6"));
        assert!(e.contains(":12:") && e.contains("want 6 columns"), "{e}");
        let e = err(&FRAME.replace("1 1 -1.0 -2.0", "1 1 -1.0 nope"));
        assert!(e.contains(":11:") && e.contains("\"nope\""), "{e}");
        let e = err(FRAME.rsplit_once("2 1 0.0").unwrap().0);
        assert!(e.contains(":12:") && e.contains("truncated"), "{e}");
        let e = err("hello\n");
        assert!(
            e.contains(":1:") && e.contains("not a LAMMPS text dump"),
            "{e}"
        );
    }

    #[test]
    fn a_gzipped_dump_reads_as_the_plain_one() {
        use std::io::Write;
        let dir = std::env::temp_dir().join(format!("durian-dump-gz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("d.lammpstrj.gz");
        let mut gz = flate2::write::GzEncoder::new(
            File::create(&path).unwrap(),
            flate2::Compression::fast(),
        );
        gz.write_all(FRAME.repeat(2).as_bytes()).unwrap();
        gz.finish().unwrap();
        assert!(is_gzip(&path));
        let frames: Vec<_> = DumpReader::open(&path)
            .unwrap()
            .map(Result::unwrap)
            .collect();
        let mut plain = read_str(&FRAME.repeat(2)).unwrap();
        plain[1].line = frames[1].line;
        assert_eq!(frames, plain);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
