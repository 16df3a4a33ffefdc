//! Throws files: CSV `throw,t,x,y,z`, one row per observation (DESIGN.md, "Files").
//!
//! Positions are as observed, in metres in the root frame; times in seconds, strictly
//! increasing within a throw, with gaps where the ball was not detected. Rows of one throw
//! are contiguous; the `throw` field is any label without a comma.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;

use super::{BallError, Observation};

const HEADER: [&str; 5] = ["throw", "t", "x", "y", "z"];

/// One recorded throw.
#[derive(Debug, Clone, PartialEq)]
pub struct Throw {
    /// Its label in the file.
    pub id: String,
    /// Observation times \[s\], strictly increasing.
    pub t_s: Vec<f64>,
    /// Observed positions \[m\], root frame, one per time.
    pub position_m: Vec<Vector3<f64>>,
}

impl Throw {
    /// Number of observations.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }
    /// Whether the throw has no observations.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
    /// Observation `i`.
    pub fn observation(&self, i: usize) -> Observation {
        Observation {
            t_s: self.t_s[i],
            position_m: self.position_m[i],
        }
    }
    /// The observations in time order.
    pub fn observations(&self) -> impl Iterator<Item = Observation> + '_ {
        (0..self.len()).map(|i| self.observation(i))
    }
    /// Position at `t_s` by linear interpolation between the two samples around it, if
    /// they are at most `max_step_s` apart (`None` outside the throw or inside a gap).
    pub fn position_at(&self, t_s: f64, max_step_s: f64) -> Option<Vector3<f64>> {
        let i = self.t_s.partition_point(|&t| t < t_s);
        if i < self.len() && self.t_s[i] == t_s {
            return Some(self.position_m[i]);
        }
        if i == 0 || i >= self.len() {
            return None;
        }
        let (t0, t1) = (self.t_s[i - 1], self.t_s[i]);
        if t1 - t0 > max_step_s {
            return None;
        }
        let w = (t_s - t0) / (t1 - t0);
        Some(self.position_m[i - 1] * (1.0 - w) + self.position_m[i] * w)
    }
}

/// A set of throws of one object.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Throws {
    /// The throws, in file order.
    pub throws: Vec<Throw>,
}

impl Throws {
    /// Number of throws.
    pub fn len(&self) -> usize {
        self.throws.len()
    }
    /// Whether there are no throws.
    pub fn is_empty(&self) -> bool {
        self.throws.is_empty()
    }
    /// Total number of observations.
    pub fn observations(&self) -> usize {
        self.throws.iter().map(Throw::len).sum()
    }

    /// Reads a throws CSV.
    pub fn load(path: &Path) -> Result<Self, BallError> {
        let text = std::fs::read_to_string(path).map_err(|source| BallError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Writes the throws as CSV.
    pub fn save(&self, path: &Path) -> Result<(), BallError> {
        std::fs::write(path, self.to_csv()).map_err(|source| BallError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// The CSV text (`throw,t,x,y,z`); numbers are written so that they parse back exactly.
    pub fn to_csv(&self) -> String {
        let mut s = HEADER.join(",");
        s.push('\n');
        for th in &self.throws {
            for (t, p) in th.t_s.iter().zip(&th.position_m) {
                let _ = writeln!(s, "{},{t},{},{},{}", th.id, p.x, p.y, p.z);
            }
        }
        s
    }

    /// Parses throws CSV text; `origin` names it in errors, which give line and column.
    pub fn parse(text: &str, origin: &str) -> Result<Self, BallError> {
        let err = |line: usize, column: usize, what: String| BallError::Parse {
            origin: origin.to_string(),
            line,
            column,
            what,
        };
        let mut rows = crate::learning::csv_rows(text);
        let (header_line, header) = match rows.next() {
            None => {
                return Err(err(
                    1,
                    1,
                    "the file is empty; expected the header `throw,t,x,y,z`".into(),
                ));
            }
            Some(Err((line, why))) => return Err(err(line, 1, why)),
            Some(Ok(row)) => row,
        };
        let cols: Vec<&str> = header.iter().collect();
        let header = cols.join(",");
        if let Some(j) = (0..HEADER.len()).find(|&j| cols.get(j) != Some(&HEADER[j])) {
            return Err(err(
                header_line,
                j + 1,
                format!("header {header:?}: expected exactly `throw,t,x,y,z`"),
            ));
        }
        if cols.len() != HEADER.len() {
            return Err(err(
                header_line,
                HEADER.len() + 1,
                format!("header {header:?}: expected exactly `throw,t,x,y,z`"),
            ));
        }
        let mut throws: Vec<Throw> = Vec::new();
        for row in rows {
            let (n, rec) = row.map_err(|(line, why)| err(line, 1, why))?;
            let fields: Vec<&str> = rec.iter().collect();
            if fields.len() != HEADER.len() {
                return Err(err(
                    n,
                    fields.len().min(HEADER.len()) + 1,
                    format!("{} fields, expected 5 (throw,t,x,y,z)", fields.len()),
                ));
            }
            let id = fields[0];
            if id.is_empty() {
                return Err(err(n, 1, "empty throw label".into()));
            }
            // Labels are written back unquoted (`to_csv`): one that needs quotes would not
            // read back the same.
            if id.contains([',', '"']) {
                return Err(err(n, 1, format!("throw label {id:?} holds a comma or a quote")));
            }
            let mut v = [0.0; 4];
            for j in 0..4 {
                let f = fields[j + 1];
                let x: f64 = f
                    .parse()
                    .map_err(|_| err(n, j + 2, format!("{} is {f:?}, not a number", HEADER[j + 1])))?;
                if !x.is_finite() {
                    return Err(err(
                        n,
                        j + 2,
                        format!("{} is {f}, not a finite number", HEADER[j + 1]),
                    ));
                }
                v[j] = x;
            }
            if throws.last().is_none_or(|t| t.id != id) {
                if throws.iter().any(|t| t.id == id) {
                    return Err(err(
                        n,
                        1,
                        format!("rows of throw {id:?} are not contiguous; sort the file by throw, then t"),
                    ));
                }
                throws.push(Throw {
                    id: id.to_string(),
                    t_s: Vec::new(),
                    position_m: Vec::new(),
                });
            }
            let th = throws.last_mut().expect("a throw was just pushed");
            if let Some(&prev) = th.t_s.last()
                && v[0] <= prev
            {
                return Err(err(
                    n,
                    2,
                    format!("t = {} does not increase (previous {prev}) in throw {id:?}", v[0]),
                ));
            }
            th.t_s.push(v[0]);
            th.position_m.push(Vector3::new(v[1], v[2], v[3]));
        }
        if throws.is_empty() {
            return Err(err(header_line + 1, 1, "no observations after the header".into()));
        }
        Ok(Self { throws })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
        let text = "throw,t,x,y,z\na,0,1,2,3\na,0.01,1.1,2,2.9\nb,0,0.1,0.2,0.3\nb,0.05,0.30000000000000004,1e-7,-4\n";
        let th = Throws::parse(text, "mem").unwrap();
        assert_eq!(th.len(), 2);
        assert_eq!(th.observations(), 4);
        assert_eq!(th.throws[1].position_m[1].x, 0.30000000000000004);
        let again = Throws::parse(&th.to_csv(), "mem").unwrap();
        assert_eq!(again, th);
        let dir = std::env::temp_dir().join(format!("catchds-throws-{}.csv", std::process::id()));
        th.save(&dir).unwrap();
        assert_eq!(Throws::load(&dir).unwrap(), th);
        std::fs::remove_file(&dir).unwrap();
    }

    #[test]
    fn errors_name_line_and_column() {
        let cases = [
            ("", "f.csv:1:1"),
            ("throw,t,x,y\n", "f.csv:1:5"),
            ("demo,t,x,y,z\n", "f.csv:1:1"),
            ("throw,t,x,y,z\n", "f.csv:2:1"),
            ("throw,t,x,y,z\na,0,1,2,3\na,0.01,1,nan,3\n", "f.csv:3:4"),
            ("throw,t,x,y,z\na,0,1,2,3\na,0.01,1,2,z\n", "f.csv:3:5"),
            ("throw,t,x,y,z\na,0,1,2,3\na,0.01,1,2\n", "f.csv:3:5"),
            ("throw,t,x,y,z\na,0,1,2,3\na,0,1,2,3\n", "f.csv:3:2"),
            ("throw,t,x,y,z\na,0,1,2,3\nb,0,1,2,3\na,1,1,2,3\n", "f.csv:4:1"),
            ("throw,t,x,y,z\n\n,0,1,2,3\n", "f.csv:3:1"),
            ("throw,t,x,y,z\n\"a,b\",0,1,2,3\n", "f.csv:2:1"),
        ];
        for (text, want) in cases {
            let e = Throws::parse(text, "f.csv").unwrap_err().to_string();
            assert!(e.starts_with(want), "{text:?}: expected {want}, got {e}");
        }
        let e = Throws::parse("throw,t,x,y,z\na,0,1,2,3\na,0,1,2,3\n", "f").unwrap_err();
        assert!(e.to_string().contains("does not increase"), "{e}");
    }

    #[test]
    fn position_at_interpolates_and_refuses_gaps() {
        let th = Throw {
            id: "a".into(),
            t_s: vec![0.0, 0.01, 0.1],
            position_m: vec![Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0), Vector3::zeros()],
        };
        assert_eq!(th.position_at(0.005, 0.02), Some(Vector3::new(0.5, 0.0, 0.0)));
        assert_eq!(th.position_at(0.01, 0.02), Some(Vector3::new(1.0, 0.0, 0.0)));
        assert_eq!(th.position_at(0.05, 0.02), None);
        assert_eq!(th.position_at(-0.01, 0.02), None);
        assert_eq!(th.position_at(0.2, 0.02), None);
    }
}
