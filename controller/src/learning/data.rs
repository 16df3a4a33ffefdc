//! Sample tables and demonstration files.
//!
//! A [`Table`] is `n` samples of dimension `d`, row-major. [`Demos`] are the
//! demonstration CSV of DESIGN.md: one row per sample, `demo,t,<state columns…>`; the
//! columns after `demo,t` are the state, in any dimension. Velocities are derived by
//! finite differences over `t` (second-order central differences inside, one-sided at the
//! two ends, as `numpy.gradient` with uneven spacing does), unless the file carries them:
//! a column `v<name>` for every state column `<name>` (`demo,t,x,y,vx,vy`) gives the
//! velocities as recorded, and the state is the other columns.

use std::fmt::Write as _;
use std::path::Path;

/// `n` samples of dimension `d`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Dimension of one sample.
    pub d: usize,
    /// `n * d` values, sample after sample.
    pub values: Vec<f64>,
}

impl Table {
    /// An empty table of dimension `d`.
    pub fn new(d: usize) -> Self {
        Self {
            d,
            values: Vec::new(),
        }
    }
    /// A table from row-major values; `values.len()` must be a multiple of `d`.
    pub fn from_rows(d: usize, values: Vec<f64>) -> Result<Self, DataError> {
        if d == 0 || !values.len().is_multiple_of(d) {
            return Err(DataError::Shape {
                what: format!("{} values cannot be split into rows of {d}", values.len()),
            });
        }
        Ok(Self { d, values })
    }
    /// Number of samples.
    pub fn n(&self) -> usize {
        self.values.len().checked_div(self.d).unwrap_or(0)
    }
    /// Sample `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.values[i * self.d..(i + 1) * self.d]
    }
    /// Appends one sample (`row.len() == d`).
    pub fn push(&mut self, row: &[f64]) {
        debug_assert_eq!(row.len(), self.d);
        self.values.extend_from_slice(row);
    }
    /// Iterator over the samples.
    pub fn rows(&self) -> impl Iterator<Item = &[f64]> {
        self.values.chunks_exact(self.d.max(1))
    }
    /// Reads a CSV with a header row in which every column is a feature.
    pub fn read_csv(path: &Path) -> Result<Self, DataError> {
        let text = read_text(path)?;
        let perr = |line: usize, what: String| DataError::Parse {
            path: path.display().to_string(),
            line,
            what,
        };
        let mut rows = csv_rows(&text);
        let d = match rows.next() {
            None => return Err(perr(1, "the file is empty; expected a header row".into())),
            Some(Err((line, why))) => return Err(perr(line, why)),
            Some(Ok((_, header))) => header.len(),
        };
        let mut t = Table::new(d);
        for row in rows {
            let (line, rec) = row.map_err(|(line, why)| perr(line, why))?;
            let fields: Vec<&str> = rec.iter().collect();
            t.push(&parse_row(path, line, &fields, d)?);
        }
        Ok(t)
    }
}

/// Why data could not be read or used.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file could not be opened.
    #[error("cannot read {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// A line of the file is not what the format says.
    #[error("{path}:{line}: {what}")]
    Parse {
        /// File.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        what: String,
    },
    /// The data has the wrong shape for what was asked.
    #[error("bad data shape: {what}")]
    Shape {
        /// What is wrong.
        what: String,
    },
}

/// One row of a CSV file: its 1-based line number and its fields, trimmed.
pub type CsvRow = (usize, csv::StringRecord);

/// The rows of CSV `text` (the `csv` crate: quoted fields may hold commas and quotes),
/// blank lines left out. An unclosed quote runs to the end of the text, as the csv crate
/// reads it; a row the reader cannot split is an error with its line number.
pub fn csv_rows(text: &str) -> impl Iterator<Item = Result<CsvRow, (usize, String)>> + '_ {
    // Line numbers from the byte offsets: the reader's own line count leaves out the blank
    // lines it skips, and a row's offset is that of the blank lines before it. Counted on
    // from the last row, so the whole file is scanned once.
    let (mut at_byte, mut at_line) = (0usize, 1usize);
    let mut line_of = move |byte: u64| {
        let mut byte = (byte as usize).min(text.len());
        while matches!(text.as_bytes().get(byte), Some(b'\n' | b'\r')) {
            byte += 1;
        }
        if byte >= at_byte {
            at_line += text.as_bytes()[at_byte..byte]
                .iter()
                .filter(|b| **b == b'\n')
                .count();
            at_byte = byte;
        }
        at_line
    };
    csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes())
        .into_records()
        .filter_map(move |r| match r {
            Ok(rec) if rec.len() == 1 && rec[0].is_empty() => None,
            Ok(rec) => {
                let line = rec.position().map_or(0, |p| line_of(p.byte()));
                Some(Ok((line, rec)))
            }
            Err(e) => {
                let line = e.position().map_or(0, |p| line_of(p.byte()));
                Some(Err((line, e.to_string())))
            }
        })
}

fn read_text(path: &Path) -> Result<String, DataError> {
    std::fs::read_to_string(path).map_err(|source| DataError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn parse_row(path: &Path, line_no: usize, fields: &[&str], d: usize) -> Result<Vec<f64>, DataError> {
    if fields.len() != d {
        return Err(DataError::Parse {
            path: path.display().to_string(),
            line: line_no,
            what: format!("{} columns, the header has {d}", fields.len()),
        });
    }
    fields
        .iter()
        .enumerate()
        .map(|(j, f)| {
            let v: f64 = f.parse().map_err(|_| DataError::Parse {
                path: path.display().to_string(),
                line: line_no,
                what: format!("column {} is {f:?}, not a number", j + 1),
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(DataError::Parse {
                    path: path.display().to_string(),
                    line: line_no,
                    what: format!("column {} is {f}, not a finite number", j + 1),
                })
            }
        })
        .collect()
}

/// One demonstration: times and states (row-major `t.len() × dim`).
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    /// Sample times \[s\], strictly increasing.
    pub t: Vec<f64>,
    /// States, one row per sample.
    pub x: Table,
    /// Velocities as recorded (the file's `v<name>` columns), one row per sample; `None`
    /// derives them from `x` ([`Demo::velocities`]).
    pub v: Option<Table>,
}

impl Demo {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// Whether the demo has no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    /// Duration from the first to the last sample \[s\].
    pub fn duration(&self) -> f64 {
        match (self.t.first(), self.t.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }
    /// Mean sample period \[s\].
    pub fn mean_dt(&self) -> f64 {
        self.duration() / (self.len().max(2) - 1) as f64
    }
    /// Velocities as recorded, or by finite differences (see the module docs), one row
    /// per sample.
    pub fn velocities(&self) -> Table {
        if let Some(v) = &self.v {
            return v.clone();
        }
        let d = self.x.d;
        let n = self.len();
        let mut v = Table {
            d,
            values: vec![0.0; n * d],
        };
        if n < 2 {
            return v;
        }
        for i in 0..n {
            for j in 0..d {
                let x = |k: usize| self.x.values[k * d + j];
                v.values[i * d + j] = if i == 0 {
                    (x(1) - x(0)) / (self.t[1] - self.t[0])
                } else if i == n - 1 {
                    (x(n - 1) - x(n - 2)) / (self.t[n - 1] - self.t[n - 2])
                } else {
                    let h1 = self.t[i] - self.t[i - 1];
                    let h2 = self.t[i + 1] - self.t[i];
                    // Second-order accurate on uneven grids.
                    (h1 * h1 * x(i + 1) - h2 * h2 * x(i - 1) + (h2 * h2 - h1 * h1) * x(i))
                        / (h1 * h2 * (h1 + h2))
                };
            }
        }
        v
    }
}

/// A set of demonstrations of one motion, all of the same state dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct Demos {
    /// Names of the state columns (from the header, after `demo,t`).
    pub columns: Vec<String>,
    /// The demonstrations, in file order.
    pub demos: Vec<Demo>,
}

impl Demos {
    /// State dimension.
    pub fn dim(&self) -> usize {
        self.columns.len()
    }

    /// Reads a demonstration CSV (`demo,t,<state…>`). Rows of one demo must be contiguous
    /// and in increasing time.
    pub fn read_csv(path: &Path) -> Result<Self, DataError> {
        let text = read_text(path)?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses demonstration CSV text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, DataError> {
        let perr = |line: usize, what: String| DataError::Parse {
            path: origin.to_string(),
            line,
            what,
        };
        let mut rows = csv_rows(text);
        let cols: Vec<String> = match rows.next() {
            None => {
                return Err(perr(
                    1,
                    "the file is empty; expected the header `demo,t,...`".into(),
                ));
            }
            Some(Err((line, why))) => return Err(perr(line, why)),
            Some(Ok((_, header))) => header.iter().map(str::to_string).collect(),
        };
        let header = cols.join(",");
        if cols.len() < 3 || cols[0] != "demo" || cols[1] != "t" {
            return Err(perr(
                1,
                format!("header {header:?}: expected `demo,t,` followed by the state columns"),
            ));
        }
        let names = &cols[2..];
        // `v<name>` beside a state column `<name>` is that column's velocity.
        let is_velocity = |c: &str| c.strip_prefix('v').is_some_and(|s| names.iter().any(|n| n == s));
        let (given, state): (Vec<usize>, Vec<usize>) =
            (0..names.len()).partition(|&j| is_velocity(&names[j]));
        let velocity_cols: Vec<usize> = if given.is_empty() {
            Vec::new()
        } else {
            let mut cols_of = Vec::with_capacity(state.len());
            for &j in &state {
                let want = format!("v{}", names[j]);
                match names.iter().position(|n| *n == want) {
                    Some(k) => cols_of.push(k),
                    None => {
                        return Err(perr(
                            1,
                            format!(
                                "header {header:?}: velocity columns are given, but not `{want}` for the state column `{}`: give one `v<name>` for every state column, or none",
                                names[j]
                            ),
                        ));
                    }
                }
            }
            if cols_of.len() != given.len() {
                return Err(perr(
                    1,
                    format!(
                        "header {header:?}: {} velocity columns for {} state columns",
                        given.len(),
                        state.len()
                    ),
                ));
            }
            cols_of
        };
        let columns: Vec<String> = state.iter().map(|&j| names[j].clone()).collect();
        let d = columns.len();
        let all = names.len();
        let mut state_row = vec![0.0; d];
        let mut velocity_row = vec![0.0; d];
        let mut demos: Vec<Demo> = Vec::new();
        let mut ids: Vec<String> = Vec::new();
        for row in rows {
            let (line, rec) = row.map_err(|(line, why)| perr(line, why))?;
            let fields: Vec<&str> = rec.iter().collect();
            if fields.len() != all + 2 {
                return Err(perr(
                    line,
                    format!("{} columns, the header has {}", fields.len(), all + 2),
                ));
            }
            let id = fields[0];
            if id.contains([',', '"']) {
                return Err(perr(line, format!("demo label {id:?} holds a comma or a quote")));
            }
            let mut nums = [0.0f64; 0].to_vec();
            for (j, f) in fields[1..].iter().enumerate() {
                let v: f64 = f.parse().map_err(|_| {
                    perr(
                        line,
                        format!("column {} ({}) is {f:?}, not a number", j + 2, cols[j + 1]),
                    )
                })?;
                if !v.is_finite() {
                    return Err(perr(
                        line,
                        format!("column {} ({}) is not finite", j + 2, cols[j + 1]),
                    ));
                }
                nums.push(v);
            }
            if ids.last().map(String::as_str) != Some(id) {
                if ids.iter().any(|s| s == id) {
                    return Err(perr(
                        line,
                        format!("rows of demo {id:?} are not contiguous; sort the file by demo, then t"),
                    ));
                }
                ids.push(id.to_string());
                demos.push(Demo {
                    t: Vec::new(),
                    x: Table::new(d),
                    v: (!velocity_cols.is_empty()).then(|| Table::new(d)),
                });
            }
            let demo = demos.last_mut().expect("a demo was just pushed");
            if let Some(&prev) = demo.t.last()
                && nums[0] <= prev
            {
                return Err(perr(
                    line,
                    format!(
                        "t = {} does not increase (previous {prev}) in demo {id:?}",
                        nums[0]
                    ),
                ));
            }
            demo.t.push(nums[0]);
            for (k, &j) in state.iter().enumerate() {
                state_row[k] = nums[1 + j];
            }
            demo.x.push(&state_row);
            if let Some(v) = &mut demo.v {
                for (k, &j) in velocity_cols.iter().enumerate() {
                    velocity_row[k] = nums[1 + j];
                }
                v.push(&velocity_row);
            }
        }
        if demos.is_empty() {
            return Err(perr(2, "no samples after the header".into()));
        }
        if let Some((j, _)) = demos.iter().enumerate().find(|(_, d)| d.len() < 3) {
            return Err(perr(0, format!("demo {:?} has fewer than 3 samples", ids[j])));
        }
        Ok(Self { columns, demos })
    }

    /// Writes the demonstrations as CSV (`demo,t,<columns…>`, then `v<column>…` when the
    /// demonstrations carry recorded velocities).
    pub fn to_csv(&self) -> String {
        let recorded = !self.demos.is_empty() && self.demos.iter().all(|d| d.v.is_some());
        let mut s = String::from("demo,t");
        for c in &self.columns {
            s.push(',');
            s.push_str(c);
        }
        if recorded {
            for c in &self.columns {
                let _ = write!(s, ",v{c}");
            }
        }
        s.push('\n');
        for (k, demo) in self.demos.iter().enumerate() {
            for (i, t) in demo.t.iter().enumerate() {
                let _ = write!(s, "{k},{t}");
                for v in demo.x.row(i) {
                    let _ = write!(s, ",{v}");
                }
                if let Some(vel) = demo.v.as_ref().filter(|_| recorded) {
                    for v in vel.row(i) {
                        let _ = write!(s, ",{v}");
                    }
                }
                s.push('\n');
            }
        }
        s
    }

    /// The demonstrations expressed relative to their own final states (each demo shifted so
    /// that it ends at the origin): the target frame in which a DS toward a goal that moves
    /// from motion to motion is learned (Kim et al. 2010, Sec. II).
    pub fn relative_to_end(&self) -> Self {
        let mut out = self.clone();
        for demo in &mut out.demos {
            let d = demo.x.d;
            let end = demo.x.row(demo.len() - 1).to_vec();
            for (i, v) in demo.x.values.iter_mut().enumerate() {
                *v -= end[i % d];
            }
        }
        out
    }

    /// The common final state of the demonstrations (their mean end point): the attractor.
    pub fn mean_end(&self) -> Vec<f64> {
        let d = self.dim();
        let mut m = vec![0.0; d];
        for demo in &self.demos {
            let last = demo.x.row(demo.len() - 1);
            for j in 0..d {
                m[j] += last[j] / self.demos.len() as f64;
            }
        }
        m
    }

    /// Every sample as a row `[x; ẋ]` (dimension `2 d`), velocities derived.
    pub fn state_velocity_table(&self) -> Table {
        let d = self.dim();
        let mut t = Table::new(2 * d);
        let mut row = vec![0.0; 2 * d];
        for demo in &self.demos {
            let v = demo.velocities();
            for i in 0..demo.len() {
                row[..d].copy_from_slice(demo.x.row(i));
                row[d..].copy_from_slice(v.row(i));
                t.push(&row);
            }
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_rows_number_lines_as_the_file_does_and_read_quoted_fields() {
        let text = "a,b\n\n  \n1, 2\n\"x,y\",3\r\n\n4,5";
        let rows: Vec<(usize, Vec<String>)> = csv_rows(text)
            .map(|r| {
                let (line, rec) = r.unwrap();
                (line, rec.iter().map(str::to_string).collect())
            })
            .collect();
        let want: Vec<(usize, Vec<String>)> = [
            (1, ["a", "b"]),
            (4, ["1", "2"]),
            (5, ["x,y", "3"]),
            (7, ["4", "5"]),
        ]
        .into_iter()
        .map(|(l, f)| (l, f.map(String::from).to_vec()))
        .collect();
        assert_eq!(rows, want);
    }

    #[test]
    fn velocities_are_exact_for_quadratics_on_uneven_grids() {
        let t = vec![0.0, 0.1, 0.25, 0.3, 0.5];
        let mut x = Table::new(1);
        for &ti in &t {
            x.push(&[3.0 * ti * ti + 2.0 * ti]);
        }
        let demo = Demo {
            t: t.clone(),
            x,
            v: None,
        };
        let v = demo.velocities();
        for i in 1..t.len() - 1 {
            assert!((v.values[i] - (6.0 * t[i] + 2.0)).abs() < 1e-12, "at {i}");
        }
    }

    #[test]
    fn parse_round_trip_and_errors_name_the_line() {
        let text = "demo,t,x,y\n0,0,1,2\n0,0.1,1.5,2\n0,0.2,2,2\n1,0,0,0\n1,0.1,1,1\n1,0.2,2,2\n";
        let d = Demos::parse(text, "mem").unwrap();
        assert_eq!(d.demos.len(), 2);
        assert_eq!(d.dim(), 2);
        let again = Demos::parse(&d.to_csv(), "mem").unwrap();
        assert_eq!(again, d);

        let bad = "demo,t,x\n0,0,1\n0,0.1,nan\n0,0.2,2\n";
        let e = Demos::parse(bad, "f.csv").unwrap_err().to_string();
        assert!(e.contains("f.csv:3"), "{e}");
        let e = Demos::parse("x,y\n1,2\n", "f.csv").unwrap_err().to_string();
        assert!(e.contains("demo,t"), "{e}");
        let e = Demos::parse("demo,t,x\n0,0,1\n0,0,2\n0,1,3\n", "f")
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not increase"), "{e}");
        let e = Demos::parse("demo,t,x\n0,0,1\n1,0,1\n0,1,2\n", "f")
            .unwrap_err()
            .to_string();
        assert!(e.contains("contiguous"), "{e}");
    }

    #[test]
    fn recorded_velocity_columns_are_used_instead_of_differences() {
        // x = t², recorded ẋ deliberately not 2t, so derived and recorded differ.
        let text = "demo,t,x,y,vx,vy\n0,0,0,1,5,6\n0,0.1,0.01,1,7,8\n0,0.2,0.04,1,9,10\n";
        let d = Demos::parse(text, "mem").unwrap();
        assert_eq!(d.columns, ["x", "y"]);
        assert_eq!(d.dim(), 2);
        let v = d.demos[0].velocities();
        assert_eq!(v.row(1), &[7.0, 8.0]);
        assert_eq!(d.demos[0].x.row(2), &[0.04, 1.0]);
        // They survive a round trip, and the relative frame keeps them.
        assert_eq!(Demos::parse(&d.to_csv(), "mem").unwrap(), d);
        assert_eq!(d.relative_to_end().demos[0].velocities().row(0), &[5.0, 6.0]);
        // Columns in another order are matched by name.
        let mixed = Demos::parse(
            "demo,t,vy,x,vx,y\n0,0,6,0,5,1\n0,1,8,1,7,1\n0,2,10,4,9,1\n",
            "mem",
        )
        .unwrap();
        assert_eq!(mixed.columns, ["x", "y"]);
        assert_eq!(mixed.demos[0].velocities().row(0), &[5.0, 6.0]);
        // Without velocity columns they are derived (the state is every column).
        let plain = Demos::parse("demo,t,x,vz\n0,0,0,1\n0,1,1,1\n0,2,4,1\n", "mem").unwrap();
        assert_eq!(plain.dim(), 2, "`vz` names no state column, so it is state");
        assert!((plain.demos[0].velocities().row(1)[0] - 2.0).abs() < 1e-12);
        // Some velocity columns but not all: refused, naming the missing one.
        let e = Demos::parse("demo,t,x,y,vx\n0,0,0,0,1\n", "f.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`vy`") && e.contains("f.csv:1"), "{e}");
    }
}
